"""A scenario's radios: every unit's MicaZ firmware and the RF medium between them.

The swarm's radios are mesh peers (thesis §5.1): every unit broadcasts once per ``RADIO_PERIOD_S``
at its own seeded phase, the medium (``radio.mac``: CSMA-CA airtime by default) reports who heard
whom (RADIO_RSSI), and the hub relays positions over exactly those links. Fast mode polls
:func:`swarm_router` in a :class:`~swarmlink.parts.radio.loop.RadioLoop` on an in-memory bus; a
sitl-mode run serves the same loop in this process's ``main``, on the run's bus server at the
scenario's speedup. The radio host writes the run's CAN log itself (every frame it reads and
sends): a recorder on the far side of the bus server fell behind with 25 radios on two cores and
kept 15 % of the frames.

    python -m swarmlink.parts.radio.host --scenario FILE|default --bus remote:127.0.0.1:PORT \\
        [--can-log can.blf] [--counters radio.json]
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from swarmlink.adapters.can.bus import open_bus
from swarmlink.adapters.can.record import CanLog
from swarmlink.laws.channel import Medium
from swarmlink.parts.clock import WallClock
from swarmlink.parts.daemon import run_daemon
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import RadioLoop, Router
from swarmlink.parts.radio.node import NodeConfig, RadioNode, Role
from swarmlink.scenario import Scenario
from swarmlink.scenario.args import add_scenario_args, scenario_from

RADIO_PERIOD_S = 1.0  # one position-size broadcast per unit per second on the radio mesh
TICK_S = 0.05  # sim seconds between the radios' ticks in the radio host
PHASE_STREAM = 1  # the radios' boot phases draw from their own stream of the scenario's seed
#: what the radio host reads off the bus: the agents' positions and any reconfiguration
RECEIVES = ("RADIO_POSITION", "RADIO_CONFIG")


def swarm_radios(scn: Scenario) -> list[RadioNode]:
    """One mesh peer per unit, node id = unit + 1, running the scenario's ``radio.law``; each
    starts at a seeded phase of the period, as motes that did not boot in step."""
    phase = np.random.default_rng([scn.seed, PHASE_STREAM]).uniform(0.0, RADIO_PERIOD_S, scn.n_units)
    return [
        RadioNode(NodeConfig(node_id=k + 1, role=Role.PEER, law=scn.radio.law,
                             r_t_dbm=scn.radio.R_t_dbm, period_s=RADIO_PERIOD_S,
                             phase_s=float(phase[k])))
        for k in range(scn.n_units)
    ]


def swarm_air(scn: Scenario) -> Air:
    """The medium between the units' radios, at their release positions until they report.
    A packet queued in a tick is handed to the MAC within the tick's span: the radio host's own
    tick, or fast mode's controller step when that is longer (it polls the radios once a step)."""
    z = scn.release_positions()
    pos = np.c_[z.real, z.imag, scn.release_altitudes_m()]
    medium = Medium(scn.n_units, scn.radio.channel_params(), rng=np.random.default_rng(scn.seed))
    jitter = max(TICK_S, 1.0 / scn.controller.rate_hz)
    return Air(list(range(1, scn.n_units + 1)), pos, medium, mac=scn.radio.mac,
               handoff_jitter_s=jitter, range_m=scn.radio.range_m)


def swarm_router(scn: Scenario) -> Router:
    return Router([*swarm_radios(scn), swarm_air(scn)])


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarmlink-radiohost", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_args(p)
    p.add_argument("--bus", required=True, help="python-can bus spec, e.g. remote:127.0.0.1:PORT")
    p.add_argument("--can-log", default=None, help="write the bus here (.blf or .asc)")
    p.add_argument("--counters", default=None,
                   help="JSON file written at exit: packets and energy per node, sim seconds")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING,
                        format="%(asctime)s radiohost %(levelname)s %(message)s")
    log: CanLog | None = None

    def build() -> tuple[RadioLoop, dict[str, object]]:
        nonlocal log
        scn = scenario_from(args)
        router = swarm_router(scn)
        log = CanLog(Path(args.can_log) if args.can_log else None, scn.n_units)
        bus = open_bus(args.bus, receive=RECEIVES)
        loop = RadioLoop(router, bus, WallClock(scn.speedup), TICK_S, record=log.on_frame,
                         bus_name=f"bus {args.bus}")
        return loop, {"units": scn.n_units, "bus": args.bus}

    def finish(loop: RadioLoop) -> None:
        assert log is not None
        log.close()
        if args.counters:
            log.counters(loop.clock.now_s()).write(Path(args.counters))

    return run_daemon("swarmlink-radiohost", build, finish=finish)


if __name__ == "__main__":
    sys.exit(main())
