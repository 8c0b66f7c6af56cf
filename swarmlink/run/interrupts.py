"""SIGTERM and SIGHUP stop a run as Ctrl-C does: scored and written as recorded, exit 128 + n.

``timeout``, ``kill``, CI runners and a closed terminal send these; Python turns only SIGINT into
KeyboardInterrupt by itself. :class:`Interrupted` is a KeyboardInterrupt, so every ``except
KeyboardInterrupt`` of a run handles all three alike and reads the signal off it.

A raise from a signal handler can be lost: it happens at whatever Python line runs next, and
some library code clears every exception there (numpy, deciding whether to defer ``array ==
Stage.COHESIVE`` to the other operand, looks ``__array_ufunc__`` up on it, which runs
``IntEnum``'s metaclass ``__getattr__``, and clears whatever that raised).
So the handlers also note the signal, and each run's loop calls :func:`raise_pending` once per
step: a stop that was swallowed is raised there, a step later.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: what stops a run; SIGINT is Ctrl-C
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_pending: int | None = None  # the stop signal that arrived inside :func:`stop_signals`


class Interrupted(KeyboardInterrupt):
    """A stop signal, raised where the run was, as Ctrl-C raises KeyboardInterrupt."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def signal_number(stop: BaseException) -> int:
    return int(getattr(stop, "signum", signal.SIGINT))


def signal_name(stop: BaseException) -> str:
    """SIGINT for a plain KeyboardInterrupt (Ctrl-C), else the signal that raised it."""
    return signal.Signals(signal_number(stop)).name


def _raise(signum: int, frame: FrameType | None) -> None:
    global _pending
    _pending = signum
    raise Interrupted(signum)


def raise_pending() -> None:
    """Raise the stop signal that arrived, in case its handler's raise was swallowed."""
    if _pending is not None:
        raise Interrupted(_pending)


@contextmanager
def stop_signals() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` inside the block (main thread only;
    elsewhere the block runs with the handlers as they are). A signal ignored when the block
    starts stays ignored, as ``nohup`` and a shell's background jobs expect."""
    global _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _pending = None
    before = {s: signal.signal(s, _raise) for s in STOP_SIGNALS
              if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
