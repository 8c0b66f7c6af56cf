"""Recording CAN traffic with python-can's own writers (.blf, .asc, and candump .log).

``python -m cantools decode`` reads candump text on stdin; a .blf or .asc recording becomes that
with ``python -m can.logconvert rec.blf rec.log`` (python-can's converter), then
``python -m cantools decode -m 0x1FFFFF80 <dbc> < rec.log``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import can

from swarmlink.errors import ParameterError

SUFFIXES = (".blf", ".asc", ".log")


def open_writer(path: str | Path) -> can.io.generic.MessageWriter:
    """python-can's writer for ``path``, chosen by suffix (BLFWriter, ASCWriter, candump log)."""
    p = Path(path)
    if p.suffix not in SUFFIXES:
        raise ParameterError(f"record path {str(p)!r}: expected a suffix in {SUFFIXES}")
    writer = can.Logger(p)
    assert isinstance(writer, can.io.generic.MessageWriter)
    return writer


def record(
    bus: can.BusABC,
    path: str | Path,
    duration_s: float,
    clock: Callable[[], float] = time.monotonic,
    max_frames: int | None = None,
    should_stop: Callable[[], bool] = lambda: False,
) -> int:
    """Write every frame ``bus`` receives for duration_s (or max_frames, or until should_stop())
    to ``path``; returns the count."""
    if not duration_s > 0:
        raise ParameterError(f"duration_s={duration_s!r}: expected > 0")
    count = 0
    end = clock() + duration_s
    with open_writer(path) as writer:
        while (
            (now := clock()) < end
            and (max_frames is None or count < max_frames)
            and not should_stop()
        ):
            msg = bus.recv(timeout=min(0.1, end - now))
            if msg is not None:
                writer.on_message_received(msg)
                count += 1
    return count
