"""The scenario on a command line: the flags every part's process takes to rebuild the run's
scenario (``--scenario FILE|default --units N --seed N --speedup X``), read and written here."""

from __future__ import annotations

import argparse

from swarmlink.scenario.reader import default, load
from swarmlink.scenario.schema import DEFAULT_SOURCE, Scenario


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="default", help="scenario TOML, or 'default' (embedded)")
    p.add_argument("--units", type=int, default=None, help="override the number of units")
    p.add_argument("--seed", type=int, default=None, help="override the seed")
    p.add_argument("--speedup", type=float, default=None, help="override the speedup")


def scenario_from(args: argparse.Namespace) -> Scenario:
    scn = default() if args.scenario == "default" else load(args.scenario)
    return scn.with_overrides(units=args.units, seed=args.seed, speedup=args.speedup)


def scenario_argv(scn: Scenario) -> list[str]:
    """The arguments that rebuild ``scn`` in a child process (source + the overridable fields)."""
    src = "default" if scn.source == DEFAULT_SOURCE else scn.source
    return ["--scenario", src, "--units", str(scn.n_units), "--seed", str(scn.seed),
            "--speedup", repr(scn.speedup)]
