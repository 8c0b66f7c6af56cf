"""`swarmlink`: the command line. Subcommands are thin; the work is in the library."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from swarmlink import scenario
from swarmlink.adapters.mavlink.transport import parse_udp_url
from swarmlink.errors import (
    LinkLostError,
    OutputError,
    ParameterError,
    ScenarioError,
    SwarmlinkError,
)
from swarmlink.reproduce.report import reproduce
from swarmlink.run import run
from swarmlink.run.folders import default_out
from swarmlink.run.interrupts import signal_name, signal_number, stop_signals
from swarmlink.run.outputs import summary
from swarmlink.run.preflight import check, preflight
from swarmlink.run.replay import replay
from swarmlink.run.sweep import parse_seeds, parse_set, sweep


def _reproduce(args: argparse.Namespace) -> int:
    if args.workers < 1:
        print(f"swarmlink reproduce: --workers {args.workers}: give 1 or more", file=sys.stderr)
        return 2
    try:
        rows = reproduce(Path(args.out), args.only, progress=not args.quiet, workers=args.workers)
    except ValueError as err:
        print(f"swarmlink reproduce: {err}", file=sys.stderr)
        return 2
    held = sum(res.holds for _, res in rows)
    for r, res in rows:
        print(f"{'holds  ' if res.holds else 'DIFFERS'}  {r.name:<14} {res.measured}")
    print(f"{held}/{len(rows)} hold; report: {Path(args.out) / 'report.md'}")
    return 0


def _check(args: argparse.Namespace) -> int:
    ok, text = check(args.file)
    print(text, file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 2


def _run(args: argparse.Namespace) -> int:
    """Exit 2 with one line when the scenario or ``--out`` cannot be used (nothing written), 1
    when a part failed, 128 + n when signal n stopped the run (scored and written as recorded)."""
    try:
        scn = scenario.load(args.file) if args.file else scenario.default()
        scn = scn.with_overrides(
            seed=args.seed, mode=args.mode, units=args.units, speedup=args.speedup
        )
        pre = preflight(scn)
        if args.gcs and scn.mode != scenario.Mode.SITL:
            raise ScenarioError(f"--gcs {args.gcs[0]}: ground stations fly with a sitl run's "
                                "processes; add --mode sitl (fast mode has no sockets)")
        for url in args.gcs:
            parse_udp_url(url)
        if args.workers != 1 and scn.mode != scenario.Mode.FAST:
            raise ScenarioError(f"--workers {args.workers}: sitl mode runs every part in a "
                                "process of its own already; --workers is fast mode's")
        if not 1 <= args.workers <= scn.n_units:
            raise ScenarioError(f"--workers {args.workers}: give 1 to the number of units "
                                f"({scn.n_units})")
    except (ScenarioError, ParameterError) as err:
        print(f"swarmlink run: {err}", file=sys.stderr)
        return 2
    for w in pre.warnings:
        print(f"swarmlink run: warning: {w}", file=sys.stderr)
    out = Path(args.out) if args.out else default_out(scn)
    try:
        with stop_signals():
            result = run(scn, out, progress=not args.quiet, force=args.force, checked=pre,
                         gcs=args.gcs, workers=args.workers)
    except OutputError as err:
        print(f"swarmlink run: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:  # during start-up: nothing flew yet, nothing scored
        print(f"swarmlink run: {signal_name(stop)} before the swarm was released; what was "
              f"written is in {out}", file=sys.stderr)
        return 128 + signal_number(stop)
    except SwarmlinkError as err:  # a part that did not start, say: its command and its words
        print(f"swarmlink run: {err} (what was written is in {out})", file=sys.stderr)
        return 1
    print(summary(scn, result, out, scn.mode))
    if "interrupted_by" in result:  # 128 + n, as a shell reports a process its signal stopped
        return 128 + int(signal.Signals[result["interrupted_by"]])
    return 0


def _sweep(args: argparse.Namespace) -> int:
    """Exit 2 when nothing could run (a grid that cannot be read, no scheduler at the address
    given), 1 when a run failed, else 0: a run whose swarm failed was scored, as ``swarmlink run``
    exits 0 on one; its problems are printed and in results.csv."""
    try:
        res = sweep(Path(args.file) if args.file else None, parse_seeds(args.seeds),
                    [parse_set(s) for s in args.set], Path(args.out), args.workers,
                    args.scheduler, progress=not args.quiet)
    except (ScenarioError, LinkLostError) as err:
        print(f"swarmlink sweep: {err}", file=sys.stderr)
        return 2
    print(f"swarmlink sweep: {len(res.rows)} runs ({res.ran} run now, {res.skipped} already "
          f"there, {res.failed} failed, {res.with_problems} with problems) -> "
          f"{' '.join(str(f) for f in res.files)}")
    for r in res.rows:
        if r["status"] == "error":
            print(f"  FAILED {r['run']}: {r['error']}", file=sys.stderr)
        elif r["status"] == "problems":
            print(f"  PROBLEMS {r['run']}: {r['problems']}")
    return 1 if res.failed else 0


def _replay(args: argparse.Namespace) -> int:
    """Exit 2 on a bad argument or a folder without a tlog; 128 + n when signal n stopped it."""
    try:
        stations = [parse_udp_url(u) for u in args.gcs]
        with stop_signals():
            done = replay(Path(args.dir), stations, args.speed)
    except (ParameterError, OutputError) as err:
        print(f"swarmlink replay: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        print(f"swarmlink replay: stopped by {signal_name(stop)}", file=sys.stderr)
        return 128 + signal_number(stop)
    print(f"swarmlink replay: {done.messages} messages of {done.vehicles} vehicles "
          f"({done.span_s:.1f} s of flight at ×{args.speed:g}) to {', '.join(args.gcs)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarmlink", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce", help="run every thesis reproduction and write a report (docs/theory.md)"
    )
    rep.add_argument(
        "--out", default="reproduce-out", help="output directory (default: %(default)s)"
    )
    rep.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        help="run only this run (or name prefix, e.g. fig3 or sec4.5); repeatable",
    )
    rep.add_argument("--workers", type=int, default=1,
                     help="processes running the reproductions side by side (default: 1)")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.set_defaults(func=_reproduce)
    run = sub.add_parser("run", help="run a scenario (default: the embedded one) and score it")
    run.add_argument(
        "file", nargs="?", default=None, help="scenario TOML (default: the embedded one)"
    )
    run.add_argument(
        "--mode", choices=tuple(scenario.Mode), default=None, help="override scenario.mode"
    )
    run.add_argument("--seed", type=int, default=None, help="override scenario.seed")
    run.add_argument("--out", default=None,
                     help="run folder, new or empty (default: runs/STEM-MODE-seedN, STEM the file's)")
    run.add_argument("--units", type=int, default=None, help="override the number of units")
    run.add_argument("--speedup", type=float, default=None, help="override scenario.speedup (sitl)")
    run.add_argument("--workers", type=int, default=1, metavar="N",
                     help="fast: step the units' vehicles and agents in N processes, same outputs "
                     "byte for byte (default 1; on two cores, 2 cuts the wall by a quarter to a half)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--gcs", action="append", default=[], metavar="udp:HOST:PORT",
                     help="sitl: stream every vehicle to this ground station and route its commands "
                     "to the vehicle they address (repeatable; e.g. udp:127.0.0.1:14550)")
    run.add_argument("--force", action="store_true",
                     help="replace the --out folder when it holds an earlier run")
    run.set_defaults(func=_run)
    sw = sub.add_parser("sweep", help="run a scenario over seeds and swept keys on dask")
    sw.add_argument("file", nargs="?", default=None, help="scenario TOML (default: the embedded one)")
    sw.add_argument("--seeds", default="1", help="seeds: N, N-M or a comma list (e.g. 1-100)")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2",
                    help="sweep a scenario key over values (repeatable; e.g. units.alt_m=200,300)")
    sw.add_argument("--out", default="runs/sweep", help="sweep folder (a rerun skips finished runs)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="workers of the embedded cluster on 127.0.0.1 (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="an existing dask scheduler to run on instead")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_sweep)
    rp = sub.add_parser("replay", help="play a recorded run's vehicles to ground stations")
    rp.add_argument("dir", help="a run folder (with flight.tlog), either mode's")
    rp.add_argument("--gcs", action="append", required=True, metavar="udp:HOST:PORT",
                    help="station to play to (repeatable; e.g. udp:127.0.0.1:14550)")
    rp.add_argument("--speed", type=float, default=1.0, help="recorded seconds per wall second")
    rp.set_defaults(func=_replay)
    chk = sub.add_parser("check", help="validate a scenario file and print its summary")
    chk.add_argument(
        "file", nargs="?", default=None, help="scenario TOML (default: the embedded one)"
    )
    chk.set_defaults(func=_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt as stop:  # outside a run (loading, the summary): nothing to score
        print(f"swarmlink: {signal_name(stop)}", file=sys.stderr)
        return 128 + signal_number(stop)


if __name__ == "__main__":
    sys.exit(main())
