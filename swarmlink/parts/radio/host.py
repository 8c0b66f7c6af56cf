"""The radio host of a sitl-mode run: every unit's MicaZ firmware and the RF medium, one process.

The same objects as fast mode (:func:`swarmlink.swarm.radio_nodes`, :func:`swarmlink.swarm.air`),
served on a real python-can bus at the scenario's speedup. It writes the run's CAN log itself
(every frame it reads and sends): a recorder on the far side of the bus server fell behind with 25
radios on two cores and kept 15% of the frames.

    python -m swarmlink.radiohost --scenario FILE|default --bus remote:127.0.0.1:PORT \\
        [--can-log can.blf] [--counters radio.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from swarmlink.adapters.can.bus import TRANSPORT_ERRORS, open_bus, shutdown
from swarmlink.errors import SwarmlinkError
from swarmlink.parts.radio.loop import Router, serve
from swarmlink.procutil import add_scenario_args, scenario_from, sim_clock, stop_flag
from swarmlink.swarm import CanLog, air, radio_nodes


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarmlink-radiohost", description=__doc__)
    add_scenario_args(p)
    p.add_argument("--bus", required=True, help="python-can bus spec, e.g. remote:127.0.0.1:PORT")
    p.add_argument("--can-log", default=None, help="write the bus here (.blf or .asc)")
    p.add_argument("--counters", default=None,
                   help="JSON file written at exit: packets and energy per node, sim seconds")
    args = p.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING, format="%(asctime)s radiohost %(levelname)s %(message)s"
    )
    try:
        scn = scenario_from(args)
        bus = open_bus(args.bus, receive=("RADIO_POSITION", "RADIO_CONFIG"))
    except (SwarmlinkError, ValueError, OSError) as err:
        print(f"swarmlink-radiohost: {err}", file=sys.stderr)
        return 2
    try:
        log = CanLog(Path(args.can_log) if args.can_log else None, scn.n_units)
        router = Router([*radio_nodes(scn), air(scn)])
    except (SwarmlinkError, ValueError, OSError) as err:
        print(f"swarmlink-radiohost: {err}", file=sys.stderr)
        shutdown(bus)
        return 2
    should_stop = stop_flag()
    print("ready", flush=True)
    clock = sim_clock(scn.speedup)
    try:
        serve(router, bus, clock=clock, should_stop=should_stop, tick_s=0.05,
              record=log.on_frame)  # every frame it reads and sends
    except TRANSPORT_ERRORS as err:  # the bus server died: nothing left to serve
        print(f"swarmlink-radiohost: bus {args.bus} lost: {type(err).__name__}: {err}",
              file=sys.stderr)
        return 1
    finally:
        shutdown(bus)
        log.close()
        if args.counters:
            with open(args.counters, "w") as fh:
                json.dump({"radio_tx": log.radio_tx.tolist(), "energy_mJ": log.energy_mJ.tolist(),
                           "sim_s": clock()}, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
