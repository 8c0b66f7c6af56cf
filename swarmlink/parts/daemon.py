"""How every swarmlink daemon runs: one loop object, polled until a signal stops it.

A part's loop (:class:`Loop`) owns its transports and its clock: :meth:`Loop.poll` takes what has
arrived and does what is due, :meth:`Loop.wait` blocks on its input. A process serves one loop with
:func:`serve`; fast mode polls every part's loop in a fixed order on one step clock instead, so both
modes run the same loops (docs/architecture.md, "Two ways to run the same loops").
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Protocol, TypeVar

from swarmlink.adapters.contracts import announce
from swarmlink.errors import LinkLostError, SwarmlinkError

MAX_WAIT_S = 0.1  # longest block on input (real s): a stop request is seen within this


class Loop(Protocol):
    """One part's I/O loop over its transports and its clock."""

    def poll(self) -> float:
        """Take what has arrived, do what is due now; real seconds until the next thing is due
        (``math.inf``: only input can make anything due)."""
        ...

    def wait(self, timeout_s: float) -> None:
        """Block until input may have arrived, or ``timeout_s`` real seconds have passed."""
        ...

    def close(self) -> None:
        """Release the transports and write what the part leaves behind."""
        ...


L = TypeVar("L", bound=Loop)


class StopFlag:
    """True once SIGTERM or SIGINT arrived (what ``kill``, ``timeout``, CI and Ctrl-C send) while
    installed as a context manager; the previous handlers come back on exit."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._old: dict[int, object] = {}

    def __call__(self) -> bool:
        return self._event.is_set()

    def set(self) -> None:
        self._event.set()

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self._event.set()

    def __enter__(self) -> StopFlag:
        if threading.current_thread() is threading.main_thread():  # only there can it listen
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            if old is not None:  # None: a handler not set from Python, nothing to restore
                signal.signal(sig, old)  # type: ignore[arg-type]


def serve(loop: Loop, stop: Callable[[], bool], max_wait_s: float = MAX_WAIT_S) -> None:
    """Poll ``loop`` until ``stop()``, blocking on its input between polls."""
    while not stop():
        due = loop.poll()
        if stop():
            break
        loop.wait(min(max(due, 0.0), max_wait_s))


def run_daemon(
    program: str,
    build: Callable[[], tuple[L, dict[str, object]]],
    until: Callable[[L], bool] = lambda loop: False,
    finish: Callable[[L], None] = lambda loop: None,
    max_wait_s: float = MAX_WAIT_S,
) -> int:
    """A daemon's life: ``build`` its loop and ready-line fields (a bad argument or a peer that
    cannot be reached: exit 2 with the reason), announce it, serve it until a signal or ``until``,
    close it and ``finish`` (write what it leaves behind). A lost link it cannot work without
    ends it with exit 1, after the close."""
    try:
        loop, fields = build()
    except (SwarmlinkError, ValueError, OSError) as err:
        print(f"{program}: {err}", file=sys.stderr)
        return 2
    with StopFlag() as stop:
        try:
            announce(program, **fields)
            serve(loop, lambda: stop() or until(loop), max_wait_s)
        except LinkLostError as err:
            print(f"{program}: {err}", file=sys.stderr)
            return 1
        finally:
            loop.close()
            finish(loop)
    return 0
