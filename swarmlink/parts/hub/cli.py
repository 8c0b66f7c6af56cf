"""``python -m swarmlink.parts.hub``: the swarm network of a sitl-mode run, on 127.0.0.1.

Agents send their datagrams to the hub's UDP port (its ready line: ``swarmlink-hub udp=HOST:PORT``);
RADIO_RSSI frames from the radio layer's bus set the links. When it stops it writes the per-link
counters to ``--counters`` (JSON, :class:`~swarmlink.adapters.contracts.HubCounters`).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from swarmlink.adapters.can.bus import open_bus
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.parts.clock import WallClock
from swarmlink.parts.daemon import run_daemon
from swarmlink.parts.hub.loop import RECEIVES, HubLoop
from swarmlink.parts.hub.relay import HubConfig, SwarmHub
from swarmlink.scenario.args import add_scenario_args, scenario_from

#: sim s the hub gathers one agent's relays (positions and references go out at 2 Hz, so this
#: delays them by a twenty-fifth of their period at most) to send them as one datagram
BATCH_S = 0.02


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarmlink-hub", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_args(p)
    p.add_argument("--bus", required=True, help="python-can bus spec of the radio layer")
    p.add_argument("--port", type=int, default=0, help="UDP port on 127.0.0.1 (0: OS-chosen)")
    p.add_argument("--counters", required=True, help="JSON file written when the hub stops")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s hub %(levelname)s %(message)s")

    def build() -> tuple[HubLoop, dict[str, object]]:
        scn = scenario_from(args)
        hub = SwarmHub(HubConfig.from_scenario(scn))
        udp = UdpTransport("127.0.0.1", args.port)
        try:
            bus = open_bus(args.bus, receive=RECEIVES)
        except BaseException:
            udp.close()
            raise
        host, port = udp.local_address
        loop = HubLoop(hub, udp, bus, WallClock(scn.speedup), bus_name=f"bus {args.bus}",
                       batch_s=BATCH_S)
        return loop, {"udp": f"{host}:{port}"}

    def finish(loop: HubLoop) -> None:
        loop.counters().write(Path(args.counters))

    return run_daemon("swarmlink-hub", build, finish=finish)


if __name__ == "__main__":
    sys.exit(main())
