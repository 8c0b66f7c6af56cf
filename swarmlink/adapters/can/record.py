"""Recording CAN traffic with python-can's own writers (.blf, .asc, and candump .log), and what a
run reads off the radio layer's frames (:class:`CanLog`).

``python -m cantools decode`` reads candump text on stdin; a .blf or .asc recording becomes that
with ``python -m can.logconvert rec.blf rec.log`` (python-can's converter), then
``python -m cantools decode -m 0x1FFFFF80 <dbc> < rec.log``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from swarmlink.adapters.can import decode
from swarmlink.adapters.contracts import RadioCounters
from swarmlink.errors import ParameterError, ProtocolError

log = logging.getLogger(__name__)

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


class CanLog:
    """The radio layer's frames: a python-can writer (None: no file) and what the outcome reads
    from them, the latest energy and the packets sent per radio (node id = unit + 1)."""

    def __init__(self, path: Path | None, n_units: int):
        self.writer = open_writer(path) if path is not None else None
        self.n = n_units
        self.energy_mJ = np.zeros(n_units)  # latest RADIO_STATUS per unit
        self.radio_tx = np.zeros(n_units, np.int64)  # RADIO_TX frames per unit (keeping up)
        self.undecodable = 0  # frames read off the bus that no DBC message decodes

    def on_frame(self, msg: can.Message) -> None:
        if self.writer is not None:
            try:
                self.writer.on_message_received(msg)
            except (OSError, ValueError) as err:  # disk full, say: stop logging, not the radios
                log.error("CAN log: %s; no more frames are written", err)
                self.writer = None
        try:
            f = decode(msg)
        except ProtocolError:
            self.undecodable += 1
            return
        if not 1 <= f.node_id <= self.n:
            return
        if f.name == "RADIO_STATUS":
            self.energy_mJ[f.node_id - 1] = float(f["energy_mJ"])
        elif f.name == "RADIO_TX":
            self.radio_tx[f.node_id - 1] += 1

    def counters(self, sim_s: float) -> RadioCounters:
        return RadioCounters(self.radio_tx.copy(), self.energy_mJ.copy(), sim_s,
                             {"undecodable": self.undecodable})

    def fill(self, counters: RadioCounters | None) -> None:
        """Take another process's counters; None (it died unrecorded): the energy is unknown
        (NaN, null in outcome.json), not zero."""
        if counters is None:
            self.energy_mJ[:] = np.nan
        else:
            self.radio_tx[:], self.energy_mJ[:] = counters.radio_tx, counters.energy_mJ

    def close(self) -> None:
        if self.writer is not None:
            self.writer.stop()
            self.writer = None
