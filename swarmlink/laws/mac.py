"""Time on the air: IEEE 802.15.4 airtime and unslotted CSMA-CA, as a discrete-event model.

Pure: no I/O and no clock. The caller hands packets in with :meth:`Csma.offer` at the time the
radio's firmware queued them, and asks with :meth:`Csma.run_until` for everything the MAC did
before a time; it senses the channel through a function it passes in (the medium knows the
gains). Numbers are the 2.4 GHz O-QPSK PHY's and the MAC's defaults (IEEE 802.15.4-2006 §6.4.1,
§7.4.2, §7.5.1.4); docs/theory.md §20 says what is modelled and what is left out.

Why the medium runs the MAC: a CC2420 decides "clear" from the energy on its antenna, which only
the medium knows; the firmware (``RadioNode``) just queues a packet, as TinyOS hands one to its
radio stack.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from swarmlink.errors import ParameterError
from swarmlink.laws import cc2420

SYMBOL_S = 16e-6
PHY_HEADER_BYTES = 6  # preamble 4 B, SFD 1 B, PHR 1 B (§6.3.1)
MAX_PSDU_BYTES = 127  # aMaxPHYPacketSize
UNIT_BACKOFF_S = 20 * SYMBOL_S  # aUnitBackoffPeriod, 320 µs
CCA_S = 8 * SYMBOL_S  # the CCA detection time, 128 µs
TURNAROUND_S = 12 * SYMBOL_S  # aTurnaroundTime RX→TX, 192 µs
MAC_MIN_BE = 3
MAC_MAX_BE = 5
MAC_MAX_CSMA_BACKOFFS = 4
CCA_THRESHOLD_DBM = float(cc2420.CCA_THR_RESET + cc2420.RSSI_OFFSET_DB)  # CC2420 reset: −77 dBm
SHR_S = 5 * 8 / cc2420.AIR_RATE_BPS  # preamble and SFD, 160 µs: a receiver is synchronised after it
#: the CC2420's CCA modes (MDMCTRL0.CCA_MODE): 1 busy on energy ≥ threshold, 2 busy while receiving
#: a valid 802.15.4 frame (carrier sense), 3 busy on either; the reset value, which TinyOS keeps, is 3
CCA_MODES = (1, 2, 3)
CCA_MODE_RESET = 3
#: the medium's MACs: the thesis' every-radio-on-air CDMA, or airtime with CSMA-CA (this module)
MACS = ("csma", "cdma")


def airtime_s(psdu_bytes: int) -> float:
    """Time on air of one PPDU: synchronisation header, PHR and the PSDU at 250 kbit/s."""
    if not 1 <= psdu_bytes <= MAX_PSDU_BYTES:
        raise ParameterError(f"psdu_bytes={psdu_bytes!r}: expected 1..{MAX_PSDU_BYTES}")
    return (PHY_HEADER_BYTES + psdu_bytes) * 8 / cc2420.AIR_RATE_BPS


@dataclass
class Transmission:
    """One packet on the air, from ``node`` (a row index of the caller's), [start_s, end_s)."""

    node: int
    start_s: float
    end_s: float
    key: object  # the caller's handle on the packet (what it was, whom it is for)

    def overlaps(self, other: Transmission) -> bool:
        return self.start_s < other.end_s and other.start_s < self.end_s


@dataclass
class _Attempt:
    node: int
    psdu_bytes: int
    key: object
    nb: int = 0
    be: int = MAC_MIN_BE


@dataclass(order=True)
class _Event:
    t_s: float
    order: int
    attempt: _Attempt = field(compare=False)


#: busy(node, t_s, on_air) -> does node's CCA, which begins at t_s, find the channel busy, with
#: ``on_air`` the transmissions that have begun by the CCA's end (the medium knows the gains)
Busy = Callable[[int, float, list[Transmission]], bool]


class Csma:
    """Unslotted CSMA-CA for ``n`` radios, seeded by ``rng``.

    An attempt waits a random ``0 … 2^BE − 1`` unit backoff periods, then listens for ``CCA_S``.
    Clear: it turns round (``TURNAROUND_S``) and transmits. Busy: ``NB += 1``, ``BE = min(BE + 1,
    macMaxBE)`` and it backs off again, until ``NB > macMaxCSMABackoffs``, a channel access
    failure. The CCA window is the vulnerable one: two radios whose windows fall within
    ``CCA_S + TURNAROUND_S`` of each other both find the channel clear and collide, as on air.
    A radio holds one attempt at a time; packets it queues meanwhile wait their turn (FIFO).
    """

    def __init__(self, n: int, rng: np.random.Generator):
        if n < 1:
            raise ParameterError(f"csma n={n!r}: expected ≥ 1 radio")
        self.n, self.rng = n, rng
        self.on_air: list[Transmission] = []  # started, not yet ended at the last event
        self.access_failures = 0
        self.airtime_total_s = 0.0
        self._events: list[_Event] = []
        self._busy_until = np.full(n, -math.inf)  # end of a radio's own attempt or transmission
        self._queue: list[list[_Attempt]] = [[] for _ in range(n)]
        self._active = np.zeros(n, bool)  # a radio has an attempt in progress
        self._order = 0
        self._now_s = -math.inf

    def offer(self, node: int, t_s: float, psdu_bytes: int, key: object) -> None:
        """Radio ``node`` queues a packet at ``t_s`` (not before the last :meth:`run_until`)."""
        if not 0 <= node < self.n:
            raise ParameterError(f"csma node={node!r}: expected 0..{self.n - 1}")
        airtime_s(psdu_bytes)  # checks the length now
        t = max(t_s, self._now_s)
        attempt = _Attempt(node, psdu_bytes, key)
        if self._active[node]:
            self._queue[node].append(attempt)
            return
        self._active[node] = True
        self._backoff(attempt, max(t, self._busy_until[node]))

    def _backoff(self, attempt: _Attempt, t_s: float) -> None:
        slots = int(self.rng.integers(0, 2**attempt.be))
        self._order += 1
        heapq.heappush(self._events, _Event(t_s + slots * UNIT_BACKOFF_S, self._order, attempt))

    def run_until(
        self, t_s: float, busy: Busy
    ) -> tuple[list[Transmission], list[object]]:
        """Every CCA before ``t_s``: returns the transmissions that started and the keys of the
        packets that failed channel access. Nothing offered later can change these: an offer at
        or after ``t_s`` starts its backoff there."""
        started: list[Transmission] = []
        failed: list[object] = []
        while self._events and self._events[0].t_s < t_s:
            ev = heapq.heappop(self._events)
            a, t = ev.attempt, ev.t_s
            self.on_air = [x for x in self.on_air if x.end_s > t]
            listening = [x for x in self.on_air if x.start_s < t + CCA_S and x.node != a.node]
            if busy(a.node, t, listening):
                a.nb += 1
                a.be = min(a.be + 1, MAC_MAX_BE)
                if a.nb > MAC_MAX_CSMA_BACKOFFS:
                    self.access_failures += 1
                    failed.append(a.key)
                    self._next(a.node, t + CCA_S)
                else:
                    self._backoff(a, t + CCA_S)
                continue
            start = t + CCA_S + TURNAROUND_S
            tx = Transmission(a.node, start, start + airtime_s(a.psdu_bytes), a.key)
            self.on_air.append(tx)
            self.airtime_total_s += tx.end_s - tx.start_s
            started.append(tx)
            self._next(a.node, tx.end_s)
        self._now_s = max(self._now_s, t_s)
        return started, failed

    def _next(self, node: int, free_s: float) -> None:
        self._busy_until[node] = free_s
        if self._queue[node]:
            self._backoff(self._queue[node].pop(0), free_s)
        else:
            self._active[node] = False
