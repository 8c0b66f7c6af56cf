"""`swarmlink reproduce`: every chapter 3–5 run of the thesis against the thesis' numbers.

A run is a function registered with :func:`run`; it gets a directory for its pictures and returns a
:class:`Result`. Runs live in chapter modules (``ch3``, ``ch4``, ``ch5``); the report writer only
collects them, so adding a row is adding one function.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

CHAPTER_MODULES = ("ch3", "ch4", "ch4_flight", "ch5")


@dataclass(frozen=True)
class Result:
    """One row of the report: what the thesis says beside what this code measured."""

    thesis_says: str
    measured: str
    tolerance: str  # the tolerance and the reason for it, in words
    holds: bool
    why: str = ""  # when it differs: the reason; when it holds: anything worth saying
    figures: tuple[str, ...] = field(default_factory=tuple)  # file names inside the out dir


@dataclass(frozen=True)
class Run:
    name: str
    title: str
    func: Callable[[Path], Result]


REGISTRY: dict[str, Run] = {}


def run(name: str, title: str) -> Callable[[Callable[[Path], Result]], Callable[[Path], Result]]:
    """Register a reproduction run under ``name`` (the thesis figure or section, e.g. ``fig3.4``)."""

    def register(func: Callable[[Path], Result]) -> Callable[[Path], Result]:
        if name in REGISTRY:
            raise ValueError(f"reproduction run {name!r} registered twice")
        REGISTRY[name] = Run(name, title, func)
        return func

    return register


def load_runs() -> dict[str, Run]:
    """Import every chapter module that exists so its runs register themselves."""
    for mod in CHAPTER_MODULES:
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as err:
            if err.name != f"{__name__}.{mod}":
                raise
    return REGISTRY
