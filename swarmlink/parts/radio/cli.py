"""`swarmlink-radio`: host emulated MicaZ radios, the RF medium, the bus server, or a recorder.

    swarmlink-radio bus [--port 0]     # serves 127.0.0.1; ready line: swarmlink-radio bus=SPEC port=N
    swarmlink-radio nodes --bus remote:127.0.0.1:PORT --nodes 1-5 --server-id 6 --law a,b,c,d,e
    swarmlink-radio nodes --bus ... --nodes 6 --role server
    swarmlink-radio medium --bus ... --layout table5.3 [--moving]
    swarmlink-radio record --bus ... --out run.blf --duration-s 10

``swarmlink-radio --nodes 1-50 ...`` (no subcommand) means ``nodes``.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import sys
from collections.abc import Sequence

import can
import numpy as np

from swarmlink.adapters.can import MAX_RADIO_NODE_ID
from swarmlink.adapters.can.bus import (
    LOOPBACK,
    TRANSPORT_ERRORS,
    make_server,
    open_bus,
    remote_spec,
    shutdown,
)
from swarmlink.adapters.can.record import record
from swarmlink.adapters.contracts import announce
from swarmlink.errors import ParameterError
from swarmlink.laws.channel import Medium
from swarmlink.laws.power import LAWS
from swarmlink.parts.clock import WallClock
from swarmlink.parts.daemon import StopFlag, run_daemon
from swarmlink.parts.radio import table53
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import RadioLoop, Router
from swarmlink.parts.radio.node import DEFAULT_LAW, NodeConfig, RadioNode, Role

PROGRAM = "swarmlink-radio"
log = logging.getLogger(PROGRAM)
COMMANDS = ("bus", "nodes", "medium", "record")
DEFAULT_NODE = NodeConfig(node_id=1, server_id=2)  # the CLI's defaults come from here


def parse_ids(text: str) -> list[int]:
    """'1-50', '3' or '1,4,7-9' -> sorted distinct node IDs in 1..125."""
    ids: set[int] = set()
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            a, b = int(lo), int(hi or lo)
            ids.update(range(a, b + 1))
    except ValueError:
        raise ParameterError(f"--nodes {text!r}: expected e.g. '1-50', '3' or '1,4,7-9'") from None
    if not ids or min(ids) < 1 or max(ids) > MAX_RADIO_NODE_ID:
        raise ParameterError(f"--nodes {text!r}: IDs must lie in 1..{MAX_RADIO_NODE_ID}")
    return sorted(ids)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarmlink-radio", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("bus", help="start the python-can-remote bus server on loopback")
    b.add_argument("--host", default=LOOPBACK)
    b.add_argument("--port", type=int, default=0, help="0 = OS-chosen (default)")

    for name in ("nodes", "medium", "record"):
        s = sub.add_parser(name)
        s.add_argument("--bus", required=True, help="virtual:NAME | remote:HOST:PORT | socketcan:IF")
        s.add_argument("--duration-s", type=float, default=0.0, help="0 = until SIGTERM")
        s.add_argument("-v", "--verbose", action="store_true")
    n = sub.choices["nodes"]
    n.add_argument("--nodes", default="1", help="node IDs hosted here, e.g. 1-50")
    n.add_argument("--role", choices=tuple(Role), type=Role, default=DEFAULT_NODE.role)
    n.add_argument("--law", default=None,
                   help="one law, or a comma list assigned to the nodes in order, of "
                   f"{sorted(LAWS)}; default by role: {DEFAULT_LAW}")
    n.add_argument("--server-id", type=int, default=0, help="the clients' server node ID")
    n.add_argument("--r-t-dbm", type=float, default=DEFAULT_NODE.r_t_dbm)
    n.add_argument("--pa-level", type=int, default=DEFAULT_NODE.pa_level)
    n.add_argument("--period-s", type=float, default=DEFAULT_NODE.period_s)
    n.add_argument("--status-period-s", type=float, default=DEFAULT_NODE.status_period_s)
    m = sub.choices["medium"]
    m.add_argument("--layout", choices=("table5.3", "grid"), default="table5.3",
                   help="table5.3: clients 1-5 around server 6 (firmware_sim.table53); "
                   "grid: the --nodes on a square grid, --spacing-m apart")
    m.add_argument("--nodes", default="1-9", help="grid layout: the node IDs on the channel")
    m.add_argument("--spacing-m", type=float, default=1.0, help="grid layout: neighbour distance")
    m.add_argument("--moving", action="store_true", help="the server walks; fading on")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--measurement-db", type=float, default=None,
                   help="σ of the RSSI measurement error (default: the layout's)")
    r = sub.choices["record"]
    r.add_argument("--out", required=True, help="a .blf, .asc or .log path")
    r.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    return p


def _nodes(args: argparse.Namespace) -> list[RadioNode]:
    ids = parse_ids(args.nodes)
    laws = (args.law or DEFAULT_LAW[args.role]).split(",")
    if len(laws) not in (1, len(ids)):
        raise ParameterError(f"--law: give one law or {len(ids)} (one per node), got {len(laws)}")
    laws = laws * len(ids) if len(laws) == 1 else laws
    return [
        RadioNode(NodeConfig(
            node_id=nid, role=args.role, law=law, r_t_dbm=args.r_t_dbm, server_id=args.server_id,
            pa_level=args.pa_level, period_s=args.period_s, status_period_s=args.status_period_s,
        ))
        for nid, law in zip(ids, laws, strict=True)
    ]


def _medium(args: argparse.Namespace) -> Air:
    params = table53.MOVING if args.moving else table53.STATIC
    if args.measurement_db is not None:
        params = dataclasses.replace(params, measurement_db=args.measurement_db)
    if args.layout == "table5.3":
        return table53.air(moving=args.moving, seed=args.seed, params=params)
    if args.moving:
        raise ParameterError("--moving: only the table5.3 layout has a moving server")
    ids = parse_ids(args.nodes)
    if not args.spacing_m > 0:
        raise ParameterError(f"--spacing-m {args.spacing_m}: expected > 0")
    side = math.ceil(math.sqrt(len(ids)))
    k = np.arange(len(ids))
    pos = args.spacing_m * np.c_[k % side, k // side].astype(float)
    return Air(ids, pos, Medium(len(ids), params, np.random.default_rng(args.seed)))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in COMMANDS and argv[0] not in ("-h", "--help"):
        argv.insert(0, "nodes")
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if getattr(args, "verbose", False) else logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stderr)
    logging.getLogger("can_remote").setLevel(logging.WARNING)  # it logs every connection at INFO
    if args.command == "bus":
        return _bus_server(args)
    if args.command == "record":
        return _record(args)
    return _radios(args)


def _bus_server(args: argparse.Namespace) -> int:
    try:
        server = make_server(args.host, args.port)
    except (ParameterError, OSError) as err:
        print(f"{PROGRAM}: {err}", file=sys.stderr)
        return 2
    port = server.server_port
    announce(PROGRAM, bus=remote_spec(port, args.host), port=port)
    log.info("bus server on ws://%s:%d/", args.host, port)
    server.timeout = 0.2
    with StopFlag() as stop:
        while not stop():
            server.handle_request()
    server.server_close()
    return 0


def _record(args: argparse.Namespace) -> int:
    try:
        bus = open_bus(args.bus)
    except (ParameterError, OSError, can.CanError) as err:
        print(f"{PROGRAM}: {err}", file=sys.stderr)
        return 2
    try:
        with StopFlag() as stop:
            announce(PROGRAM, record=args.out, bus=args.bus)
            n = record(bus, args.out, args.duration_s or math.inf, max_frames=args.max_frames,
                       should_stop=stop)
        log.info("recorded %d frames to %s", n, args.out)
        return 0
    except TRANSPORT_ERRORS as err:
        log.error("bus %s lost: %s: %s", args.bus, type(err).__name__, err)
        return 1
    finally:
        shutdown(bus)


def _radios(args: argparse.Namespace) -> int:
    """``nodes`` and ``medium``: endpoints behind a RadioLoop on the bus, on the wall clock."""

    def build() -> tuple[RadioLoop, dict[str, object]]:
        endpoints: list[RadioNode] | list[Air] = (
            _nodes(args) if args.command == "nodes" else [_medium(args)]
        )
        loop = RadioLoop(Router(endpoints), open_bus(args.bus), WallClock(), bus_name=f"bus {args.bus}")
        log.info("%s up on %s: %s", args.command, args.bus, ", ".join(map(repr, endpoints)))
        what = args.nodes if args.command == "nodes" else args.layout
        return loop, {args.command: what, "bus": args.bus}

    def until(loop: RadioLoop) -> bool:
        return bool(args.duration_s) and loop.clock.now_s() >= args.duration_s

    def finish(loop: RadioLoop) -> None:
        for e in loop.router.endpoints:
            log.info("%r: bad frames %d", e, e.bad_frame_count)
        log.info("endpoint failures and send errors: %d", loop.router.error_count)

    return run_daemon(PROGRAM, build, until=until, finish=finish)


if __name__ == "__main__":
    raise SystemExit(main())
