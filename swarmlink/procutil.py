"""Small pieces every swarmlink process shares: load the scenario it was started with, stop on
SIGTERM/SIGINT, a clock that runs at the scenario's speedup, and a parent's read of a child's
first line."""

from __future__ import annotations

import argparse
import selectors
import signal
import subprocess
import time
from collections.abc import Callable

from swarmlink.scenario import Scenario, default, load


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
    src = "default" if scn.source == "<default>" else scn.source
    return [
        "--scenario",
        src,
        "--units",
        str(scn.n_units),
        "--seed",
        str(scn.seed),
        "--speedup",
        repr(scn.speedup),
    ]


def stop_flag() -> Callable[[], bool]:
    """SIGTERM or SIGINT set it; the process finishes its loop, writes what it has, and exits."""
    stopped = {"flag": False}

    def handler(signum: int, frame: object) -> None:
        stopped["flag"] = True

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return lambda: stopped["flag"]


def sim_clock(speedup: float, start: float | None = None) -> Callable[[], float]:
    """Sim seconds since ``start`` (default: now) at wall × speedup."""
    t0 = time.monotonic() if start is None else start
    return lambda: (time.monotonic() - t0) * speedup


def first_line(proc: subprocess.Popen[str], timeout_s: float) -> str:
    """The child's first line of stdout, stripped; "" when it exits or stays silent for
    ``timeout_s`` (a child that hangs without a word must not hang its parent)."""
    assert proc.stdout is not None
    end = time.monotonic() + timeout_s
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while (left := end - time.monotonic()) > 0.0:
            if sel.select(timeout=min(left, 0.5)):
                return proc.stdout.readline().strip()
            if proc.poll() is not None:
                return ""
    return ""
