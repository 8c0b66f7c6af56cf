"""`swarmlink`: the command line. Subcommands are thin; the work is in the library."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from swarmlink import scenario
from swarmlink.errors import ScenarioError, SwarmlinkError
from swarmlink.reproduce.report import reproduce
from swarmlink.run import run
from swarmlink.run.outputs import summary


def _reproduce(args: argparse.Namespace) -> int:
    try:
        rows = reproduce(Path(args.out), args.only, progress=not args.quiet)
    except ValueError as err:
        print(f"swarmlink reproduce: {err}", file=sys.stderr)
        return 2
    held = sum(res.holds for _, res in rows)
    for r, res in rows:
        print(f"{'holds  ' if res.holds else 'DIFFERS'}  {r.name:<14} {res.measured}")
    print(f"{held}/{len(rows)} hold; report: {Path(args.out) / 'report.md'}")
    return 0


def _check(args: argparse.Namespace) -> int:
    ok, text = scenario.check(args.file)
    print(text, file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 2


def _run(args: argparse.Namespace) -> int:
    try:
        scn = scenario.load(args.file) if args.file else scenario.default()
        scn = scn.with_overrides(
            seed=args.seed, mode=args.mode, units=args.units, speedup=args.speedup
        )
    except ScenarioError as err:
        print(f"swarmlink run: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / f"{scn.name}-{scn.mode}-seed{scn.seed}"
    try:
        result = run(scn, out, progress=not args.quiet)
    except KeyboardInterrupt:  # during start-up: nothing flew yet, so nothing to write
        print("swarmlink run: interrupted before the swarm was released", file=sys.stderr)
        return 130
    except SwarmlinkError as err:  # a part that did not start, say: its command and its words
        print(f"swarmlink run: {err}", file=sys.stderr)
        return 1
    print(summary(scn, result, out, scn.mode))
    return 130 if "interrupted_at_s" in result else 0  # 128 + SIGINT, as a shell reports it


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
    run.add_argument("--out", default=None, help="run directory (default: runs/NAME-MODE-seedN)")
    run.add_argument("--units", type=int, default=None, help="override the number of units")
    run.add_argument("--speedup", type=float, default=None, help="override scenario.speedup (sitl)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)
    chk = sub.add_parser("check", help="validate a scenario file and print its summary")
    chk.add_argument(
        "file", nargs="?", default=None, help="scenario TOML (default: the embedded one)"
    )
    chk.set_defaults(func=_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
