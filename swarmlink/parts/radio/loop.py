"""Wiring sans-I/O radio endpoints (RadioNode, Air) to each other and to a python-can bus.

:class:`Router` delivers frames between the endpoints one process hosts exactly as a bus does
(everyone but the sender), so in-memory stepping (``run_lockstep`` for the chapter-5 emulation,
:meth:`Router.tick`/:meth:`Router.receive` from fast mode's loop) and ``serve`` (a real python-can
bus, a clock: sitl mode) run the same objects.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Protocol

import can

from swarmlink.adapters.can import BROADCAST, addressee, decode
from swarmlink.errors import ParameterError, ProtocolError

log = logging.getLogger(__name__)

MAX_FRAMES_PER_EVENT = 1_000_000  # a guard against a feedback loop between endpoints
MAX_DRAIN = 200  # frames read from the bus in a row before the endpoints get their tick


class Endpoint(Protocol):
    """A bus participant. One with a ``node_id`` attribute (a radio) declares that it acts only on
    frames addressed to it or to every node (:func:`swarmlink.can.addressee`); one without (the
    medium) sees every frame."""

    def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]: ...

    def tick(self, now_s: float) -> list[can.Message]: ...


class Router:
    """Local bus between endpoints; :meth:`receive`/:meth:`tick` return frames for the wire.

    A frame addressed to one node goes to that node and to the endpoints without a node ID only:
    the mesh's RSSI and ACK frames are each for one radio, so a packet among N radios costs O(N)
    deliveries instead of O(N²) (the others would decode it and drop it).
    """

    def __init__(self, endpoints: Sequence[Endpoint], tap: Callable[[can.Message], None] | None = None):
        self.endpoints = list(endpoints)
        self.tap = tap  # sees every frame the endpoints send (in-memory stepping: tests, plots)
        self.error_count = 0
        self._everyone = list(range(len(self.endpoints)))
        self._listen_all: list[int] = []
        by_node: dict[int, list[int]] = {}
        for k, ep in enumerate(self.endpoints):
            nid = getattr(ep, "node_id", None)
            if nid is None:
                self._listen_all.append(k)
            else:
                by_node.setdefault(int(nid), []).append(k)
        # who gets a frame for each node: that node's endpoints and the listen-all ones, in order
        self._for_node = {nid: sorted(self._listen_all + ks) for nid, ks in by_node.items()}

    def _targets(self, msg: can.Message) -> list[int]:
        try:
            to = addressee(decode(msg))
        except ProtocolError:
            return self._everyone  # each endpoint counts the bad frame itself
        if to == BROADCAST:
            return self._everyone
        return self._for_node.get(to, self._listen_all)

    def tick(self, now_s: float) -> list[can.Message]:
        out: list[can.Message] = []
        for k, ep in enumerate(self.endpoints):
            out.extend(self._run(k, ep.tick(now_s), now_s))
        return out

    def receive(self, msg: can.Message, now_s: float) -> list[can.Message]:
        """A frame from the wire: to every endpoint; returns what they sent in answer."""
        return self._run(None, [msg], now_s)

    def _run(self, src: int | None, msgs: list[can.Message], now_s: float) -> list[can.Message]:
        """Deliver ``msgs`` from endpoint ``src`` (None: the wire) and every answer, breadth first."""
        queue = deque((src, m) for m in msgs)
        wire: list[can.Message] = []
        n = 0
        while queue:
            k, msg = queue.popleft()
            if k is not None:
                wire.append(msg)
                if self.tap is not None:
                    self.tap(msg)
            n += 1
            if n > MAX_FRAMES_PER_EVENT:
                raise ParameterError("router: endpoints keep answering each other (feedback loop)")
            for j in self._targets(msg):
                if j == k:
                    continue
                ep = self.endpoints[j]
                try:
                    queue.extend((j, r) for r in ep.on_frame(msg, now_s))
                except Exception:  # a networked process never dies on a frame: log, count, go on
                    self.error_count += 1
                    log.exception("endpoint %d failed on frame 0x%08X", j, msg.arbitration_id)
        return wire


def run_lockstep(router: Router, duration_s: float, dt_s: float) -> int:
    """Tick every endpoint at t = k·dt_s for k = 0..duration/dt; frames arrive instantly.

    Returns the number of ticks. Deterministic: the order of events is fixed by the endpoints' order.
    """
    if not (dt_s > 0 and duration_s >= 0):
        raise ParameterError(f"dt_s={dt_s!r}, duration_s={duration_s!r}: expected > 0 and ≥ 0")
    ticks = round(duration_s / dt_s)
    for k in range(ticks + 1):
        router.tick(k * dt_s)
    return ticks + 1


def serve(
    router: Router,
    bus: can.BusABC,
    clock: Callable[[], float] = time.monotonic,
    duration_s: float | None = None,
    tick_s: float = 0.005,
    should_stop: Callable[[], bool] = lambda: False,
    record: Callable[[can.Message], None] | None = None,
) -> None:
    """Run the router on a python-can bus with ``clock`` until duration_s passes or should_stop().

    ``record`` sees every frame read from the bus and every frame sent on it; a send that fails
    is counted in ``router.error_count`` and not recorded, so the log holds what was on the wire.
    """
    start = clock()
    next_tick = start

    def send(frames: list[can.Message]) -> None:
        for m in frames:
            try:
                bus.send(m)
            except can.CanError as err:
                router.error_count += 1
                log.warning("bus send failed for 0x%08X: %s", m.arbitration_id, err)
                continue
            if record is not None:
                record(m)

    while not should_stop() and (duration_s is None or clock() - start < duration_s):
        msg = bus.recv(timeout=max(0.0, next_tick - clock()))
        drained = 0
        while msg is not None:  # everything waiting, not one frame per tick (it would pile up)
            if record is not None:
                record(msg)
            send(router.receive(msg, clock()))
            drained += 1
            msg = bus.recv(timeout=0.0) if drained < MAX_DRAIN else None
        now = clock()
        if now >= next_tick:
            send(router.tick(now))
            next_tick = max(next_tick + tick_s, now)
