"""Wiring sans-I/O radio endpoints (RadioNode, Air) to each other and to a python-can bus.

:class:`Router` delivers frames between the endpoints one process hosts exactly as a bus does
(everyone but the sender); :class:`RadioLoop` puts a router on a bus with a clock (the radio host,
``swarmlink-radio``, and fast mode's in-memory bus), and :func:`run_lockstep` steps one alone for
the chapter-5 emulation.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Sequence
from typing import Protocol

import can

from swarmlink.adapters.can import BROADCAST, addressee, decode
from swarmlink.adapters.can.bus import TRANSPORT_ERRORS, shutdown
from swarmlink.errors import LinkLostError, ParameterError, ProtocolError
from swarmlink.parts.clock import Clock

log = logging.getLogger(__name__)

MAX_FRAMES_PER_EVENT = 1_000_000  # a guard against a feedback loop between endpoints
MAX_DRAIN = 200  # frames read from the bus in a row before the endpoints get their tick


class Endpoint(Protocol):
    """A bus participant. One with a ``node_id`` attribute (a radio) declares that it acts only on
    frames addressed to it or to every node (:func:`swarmlink.adapters.can.addressee`), and with a
    ``receives`` attribute only on frames of those DBC names; one without a ``node_id`` (the
    medium) sees every frame."""

    bad_frame_count: int  # frames it could not use

    def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]: ...

    def tick(self, now_s: float) -> list[can.Message]: ...


class Router:
    """Local bus between endpoints; :meth:`receive`/:meth:`tick` return frames for the wire.

    A frame addressed to one node goes to that node and to the endpoints without a node ID only:
    the mesh's RSSI and ACK frames are each for one radio, so a packet among N radios costs O(N)
    deliveries instead of O(N²) (the others would decode it and drop it). A broadcast frame skips
    the radios that do not receive its name: every radio's RADIO_TX, STATUS and position is for
    the medium alone, and N radios decoding each to drop it were O(N²) too.
    """

    def __init__(self, endpoints: Sequence[Endpoint], tap: Callable[[can.Message], None] | None = None):
        self.endpoints = list(endpoints)
        self.tap = tap  # sees every frame the endpoints send (in-memory stepping: tests, plots)
        self.error_count = 0
        self._everyone = list(range(len(self.endpoints)))
        self._node_of: dict[int, int] = {}  # endpoint -> its node id (the others listen to all)
        for k, ep in enumerate(self.endpoints):
            nid = getattr(ep, "node_id", None)
            if nid is not None:
                self._node_of[k] = int(nid)
        self._targets_of: dict[tuple[int, str], list[int]] = {}  # (addressee, name) -> endpoints

    def _targets(self, msg: can.Message) -> list[int]:
        try:
            frame = decode(msg)
        except ProtocolError:
            return self._everyone  # each endpoint counts the bad frame itself
        key = (addressee(frame), frame.name)
        targets = self._targets_of.get(key)
        if targets is None:  # who gets it, in the endpoints' order: listen-all ones, its radios
            to, name = key
            targets = self._targets_of[key] = [
                k for k, ep in enumerate(self.endpoints)
                if k not in self._node_of
                or (to in (BROADCAST, self._node_of[k]) and name in getattr(ep, "receives", (name,)))
            ]  # fmt: skip
        return targets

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


class RadioLoop:
    """A :class:`Router`'s endpoints on a python-can bus, ticked every ``tick_s`` of ``clock``.

    The radio host serves it on the run's bus server; fast mode polls the same loop on an
    in-memory bus. ``record`` sees every frame read from the bus and every frame sent on it; a
    send that fails is counted in ``router.error_count`` and not recorded, so the log holds what
    was on the wire. A bus that goes away ends the loop (:class:`~swarmlink.errors.LinkLostError`):
    radios without a medium have nothing left to do.
    """

    def __init__(
        self,
        router: Router,
        bus: can.BusABC,
        clock: Clock,
        tick_s: float = 0.005,
        record: Callable[[can.Message], None] | None = None,
        bus_name: str = "bus",
    ):
        self.router, self.bus, self.clock = router, bus, clock
        self.tick_s = tick_s
        self.bus_name = bus_name  # for messages: "bus remote:127.0.0.1:PORT"
        self.record = record
        self._next_tick = clock.now_s()
        self._held: can.Message | None = None  # a frame :meth:`wait` read ahead

    def poll(self) -> float:
        try:
            self._drain()
            now = self.clock.now_s()
            if now >= self._next_tick:
                self._send(self.router.tick(now))
                self._next_tick = max(self._next_tick + self.tick_s, now)
        except TRANSPORT_ERRORS as err:
            raise LinkLostError(f"{self.bus_name} lost: {type(err).__name__}: {err}") from err
        return self.clock.real_s_until(self._next_tick)

    def _drain(self) -> None:
        """Everything waiting, not one frame per tick (it would pile up), up to MAX_DRAIN."""
        msg, self._held = self._held or self.bus.recv(timeout=0.0), None
        drained = 0
        while msg is not None:
            if self.record is not None:
                self.record(msg)
            self._send(self.router.receive(msg, self.clock.now_s()))
            drained += 1
            msg = self.bus.recv(timeout=0.0) if drained < MAX_DRAIN else None

    def _send(self, frames: list[can.Message]) -> None:
        for m in frames:
            try:
                self.bus.send(m)
            except can.CanError as err:
                self.router.error_count += 1
                log.warning("bus send failed for 0x%08X: %s", m.arbitration_id, err)
                continue
            if self.record is not None:
                self.record(m)

    def wait(self, timeout_s: float) -> None:
        if self._held is None:
            try:
                self._held = self.bus.recv(timeout=max(0.0, timeout_s))
            except TRANSPORT_ERRORS as err:
                raise LinkLostError(f"{self.bus_name} lost: {type(err).__name__}: {err}") from err

    def close(self) -> None:
        shutdown(self.bus)
