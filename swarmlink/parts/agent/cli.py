"""``swarmlink-agent``: one unit's controller daemon against its vehicle, the swarm hub and CAN.

    swarmlink-agent --scenario FILE|default --unit 0 --vehicle 127.0.0.1:5760 \\
        --hub 127.0.0.1:PORT [--bus remote:127.0.0.1:PORT] [--tracks agent-1.csv] \\
        [--units N] [--seed N] [--speedup X]

The vehicle is any MAVLink autopilot reachable over UDP (the agent sends first, as pymavlink's
``udpout`` does). The controller runs at ``controller.rate_hz`` of its vehicle's time, run on at
wall time × speedup between reports (the scenario's speedup unless ``--speedup`` is given: 1
against a vehicle that flies in real time).
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
from collections.abc import Sequence
from pathlib import Path

from swarmlink.adapters.can.bus import open_bus
from swarmlink.adapters.contracts import AgentTrackWriter, write_json
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.parts.agent.config import AgentConfig
from swarmlink.parts.agent.loop import NO_FIX_WAIT_S, SWARM_RECEIVE_BUFFER_BYTES, AgentLoop
from swarmlink.parts.agent.node import Agent
from swarmlink.parts.clock import FollowClock, WallClock
from swarmlink.parts.daemon import run_daemon
from swarmlink.scenario.args import add_scenario_args, scenario_from


def hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` with the host resolved, so it compares equal to where datagrams come from."""
    host, _, port = text.rpartition(":")
    try:
        return socket.gethostbyname(host or "127.0.0.1"), int(port)
    except (OSError, ValueError) as err:
        raise argparse.ArgumentTypeError(f"{text!r}: expected HOST:PORT ({err})") from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarmlink-agent", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_args(p)
    p.add_argument("--unit", type=int, required=True, help="0-based unit index (system id = unit + 1)")
    p.add_argument("--vehicle", type=hostport, required=True, help="HOST:PORT of the vehicle's MAVLink")
    p.add_argument("--hub", type=hostport, default=None, help="HOST:PORT of the swarm hub")
    p.add_argument("--bus", default=None, help="python-can bus spec of the radio layer")
    p.add_argument("--tracks", default=None, help="write one CSV row per controller tick here")
    p.add_argument("--counters", default=None,
                   help="JSON file written at exit: what this agent refused, by kind")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s agent %(levelname)s %(message)s")
    tracks: AgentTrackWriter | None = None

    def build() -> tuple[AgentLoop, dict[str, object]]:
        nonlocal tracks
        scn = scenario_from(args)
        agent = Agent(AgentConfig.from_scenario(scn, args.unit))
        vehicle = UdpTransport()
        swarm = UdpTransport(receive_buffer_bytes=SWARM_RECEIVE_BUFFER_BYTES)
        bus = open_bus(args.bus, receive=()) if args.bus else None  # it only sends
        tracks = AgentTrackWriter(Path(args.tracks)) if args.tracks else None
        loop = AgentLoop(agent, vehicle, args.vehicle, swarm, args.hub, bus,
                         FollowClock(WallClock(scn.speedup)), tracks.write if tracks else None,
                         bus_name=f"bus {args.bus}")
        (vh, vp), (sh, sp) = vehicle.local_address, swarm.local_address
        return loop, {"unit": args.unit, "sysid": agent.cfg.system_id,
                      "vehicle_udp": f"{vh}:{vp}", "swarm_udp": f"{sh}:{sp}"}

    def finish(loop: AgentLoop) -> None:
        if tracks is not None:
            tracks.close()
        if args.counters:
            write_json(Path(args.counters), {"rejected": loop.rejections()})

    return run_daemon("swarmlink-agent", build, finish=finish, max_wait_s=NO_FIX_WAIT_S)


if __name__ == "__main__":
    sys.exit(main())
