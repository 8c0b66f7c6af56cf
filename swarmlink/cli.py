"""`swarmlink`: the command line. Subcommands are thin; the work is in the library."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def _reproduce(args: argparse.Namespace) -> int:
    from .reproduce.report import reproduce

    try:
        rows = reproduce(Path(args.out), args.only, progress=not args.quiet)
    except ValueError as err:
        print(f"swarmlink reproduce: {err}", file=sys.stderr)
        return 2
    held = sum(res.holds for _, res in rows)
    for run, res in rows:
        print(f"{'holds  ' if res.holds else 'DIFFERS'}  {run.name:<14} {res.measured}")
    print(f"{held}/{len(rows)} hold; report: {Path(args.out) / 'report.md'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarmlink", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce", help="run every thesis reproduction (SPEC §8) and write a report"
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
