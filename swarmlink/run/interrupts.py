"""SIGTERM and SIGHUP stop a run as Ctrl-C does: scored and written as recorded, exit 128 + n.

``timeout``, ``kill``, CI runners and a closed terminal send these; Python turns only SIGINT into
KeyboardInterrupt by itself. :class:`Interrupted` is a KeyboardInterrupt, so every ``except
KeyboardInterrupt`` of a run handles all three alike and reads the signal off it.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: what stops a run like Ctrl-C (SIGINT needs no handler: Python raises KeyboardInterrupt)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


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
    raise Interrupted(signum)


@contextmanager
def stop_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP raise :class:`Interrupted` inside the block (main thread only; elsewhere
    the block runs with the handlers as they are)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.signal(s, _raise) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
