"""fast mode's units: the vehicles and agents of a span of units on one in-memory network, CAN
wire and step clock, in the run's own process or in a worker process of their own.

A run with ``workers`` > 1 keeps the first span itself and gives each other span to a worker
(:class:`WorkerUnits` here, :func:`serve` there). Each step the run sends a worker the time, the
datagrams the hub relayed to its agents and the units to kill; the worker ticks its agents (its
vehicles flew that step ahead, while the run served its radios and hub) and answers with what
left its units for the rest of the run (:class:`StepOut`), each list in the order it was sent.
The run feeds those on after its own span's, so every queue of the run holds what one process
stepping every unit in order would have put there: the outputs are the same byte for byte
(docs/architecture.md §4, "fast mode with workers").
"""

from __future__ import annotations

import itertools
import logging
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import can

from swarmlink.adapters.can.bus import MemoryCanNetwork
from swarmlink.adapters.contracts import TickRecord
from swarmlink.adapters.mavlink.codec import Datagram
from swarmlink.adapters.mavlink.transport import Address, MemoryHub, MemoryTransport
from swarmlink.parts.agent.loop import AgentLoop
from swarmlink.parts.clock import FollowClock, StepClock
from swarmlink.parts.vehicle.loop import VehicleLoop
from swarmlink.run import build
from swarmlink.scenario import Scenario

log = logging.getLogger(__name__)

HUB: Address = "hub"
RECORDER: Address = "recorder"
DRAIN_ALL = 1 << 30  # a worker hands on everything its units sent in a step
#: how long a lock-stepped end polls for the other's message before it blocks (see recv)
SPIN_S = 0.05
CLOSE_WAIT_S = 10.0  # a closing worker's counters, then its exit: how long the run waits for each


def vehicle_address(k: int) -> Address:
    return ("vehicle", k)


def swarm_address(k: int) -> Address:
    """Where unit k's agent hears the swarm hub."""
    return ("agent-swarm", k)


def to_vehicle(dst: Address) -> bool:
    """A datagram to a vehicle: an agent's setpoint or heartbeat, which the tlog records."""
    return isinstance(dst, tuple) and dst[0] == "vehicle"


def serve_units(n: int) -> float:
    """What the run's own process does beside its units (the recorder, the radios, the hub), in
    units' worth of vehicle and agent work: fitted to the timed parts of 60 sim s with 2 workers,
    about 3 at the default's 12 units and 38 at ``bench/swarm_100_local.toml``'s 100; the radio
    medium and the hub grow faster than N. Only the wall time depends on it, never an output."""
    return 0.15 * n**1.2


def spans(n: int, workers: int) -> list[range]:
    """``n`` units in ``workers`` contiguous spans, the first the run's own, each worker's as
    equal as they come: the own span is smaller by :func:`serve_units`, so that every process
    has about as much to do each step."""
    if workers == 1:
        return [range(n)]
    own = int((n - serve_units(n) * (workers - 1)) / workers + 0.5)
    own = max(1, min(n - workers + 1, own))
    size, extra = divmod(n - own, workers - 1)
    bounds = [0, own]
    for w in range(workers - 1):
        bounds.append(bounds[-1] + size + (w < extra))
    return [range(a, b) for a, b in itertools.pairwise(bounds)]


class UnitGroup:
    """The vehicles and agents of ``units``: each vehicle streams to its agent and to
    :data:`RECORDER`, each agent sends the swarm to :data:`HUB` and its radio's position on
    ``wire``; ``track(k)`` takes unit k's tick records."""

    def __init__(self, scn: Scenario, units: range, clock: StepClock, net: MemoryHub,
                 wire: MemoryCanNetwork, track: Callable[[int], Callable[[TickRecord], None]]):
        self.units = units
        nodes = build.vehicles(scn, clock, (RECORDER,), units)
        self.vehicles = [VehicleLoop(v, net.transport(vehicle_address(k)))
                         for k, v in zip(units, nodes, strict=True)]
        self.agents = [
            AgentLoop(agent, net.transport(("agent", k)), vehicle_address(k),
                      net.transport(swarm_address(k)), HUB, wire.bus(receive=()),
                      FollowClock(clock), track(k))
            for k, agent in zip(units, build.agents(scn, units), strict=True)
        ]  # fmt: skip
        self.dead: set[int] = set()

    def poll_vehicles(self) -> None:
        for k, v in zip(self.units, self.vehicles, strict=True):
            if k not in self.dead:
                v.poll()

    def poll_agents(self) -> None:
        for a in self.agents:
            a.poll()

    def kill(self, unit: int) -> None:
        """The unit's vehicle stops (a dead SITL): no more datagrams, none taken."""
        self.dead.add(unit)
        self.vehicles[unit - self.units.start].close()

    def rejections(self) -> tuple[list[dict[str, int]], list[dict[str, int]]]:
        """(each vehicle's, each agent's) refusals so far, in unit order."""
        return ([v.node.endpoint.rejections() for v in self.vehicles],
                [a.rejections() for a in self.agents])

    def close(self) -> None:
        for k, v in zip(self.units, self.vehicles, strict=True):
            if k not in self.dead:
                v.close()
        for a in self.agents:
            a.close()


@dataclass
class StepOut:
    """What left a worker's units in one step for the rest of the run, each in send order."""

    to_recorder: list[tuple[bytes, int]]  # (datagram, unit): its vehicles' streams
    setpoints: list[bytes]  # what its agents sent their vehicles
    tracks: list[tuple[int, TickRecord]]
    to_hub: list[tuple[bytes, int]]  # (datagram, unit)
    frames: list[can.Message]


def plain(pairs: Iterable[tuple[bytes, int]]) -> list[tuple[bytes, int]]:
    """(datagram, unit) pairs with each datagram as plain bytes, one object for one datagram
    however many ends it reached, so a pickle carries it once and the other side parses it once."""
    memo: dict[int, tuple[bytes, bytes]] = {}  # id -> (the datagram, held so its id stays its
    out = []  # own; its bytes)
    for d, k in pairs:
        seen = memo.get(id(d))
        if seen is None:
            seen = memo[id(d)] = (d, bytes(d))
        out.append((seen[1], k))
    return out


def recv(conn: Connection) -> Any:
    """``conn.recv()``, polled for up to :data:`SPIN_S` first, the CPU yielded to whoever wants
    it meanwhile. Blocked for each of a step's messages, the two processes of a run on this
    2-core VM ran their units at two thirds of one process's speed (an idle CPU halts, and wakes
    slow and cold); polled, at nine tenths."""
    deadline = time.perf_counter() + SPIN_S
    while not conn.poll() and time.perf_counter() < deadline:
        os.sched_yield()
    return conn.recv()


class ServedUnits:
    """A worker's side: its units and what they sent, between the run's messages."""

    def __init__(self, scn: Scenario, units: range):
        self.units = units
        self.setpoints: list[bytes] = []
        self.tracks: list[tuple[int, TickRecord]] = []
        self.clock = StepClock()
        net = MemoryHub(tap=self._tap)
        wire = MemoryCanNetwork()
        self.group = UnitGroup(scn, units, self.clock, net, wire, self._track)
        self.recorder, self.hub = net.transport(RECORDER), net.transport(HUB)
        self.radio = wire.bus()  # every frame its agents send
        self.streams: list[tuple[bytes, int]] = []  # the vehicles' to the recorder, this step
        #: each vehicle's refusals before a flight ahead whose tick has not come (the run may
        #: stop first: then that flight never happened); a vehicle killed after one keeps them
        self.ahead: list[dict[str, int]] | None = None
        self.frozen: dict[int, dict[str, int]] = {}

    def _tap(self, data: bytes, src: Address, dst: Address) -> None:
        if to_vehicle(dst):
            self.setpoints.append(bytes(data))

    def _track(self, k: int) -> Callable[[TickRecord], None]:
        return lambda record: self.tracks.append((k, record))

    def fly(self, t_s: float) -> None:
        """The vehicles fly to ``t_s`` ahead of the agents' tick there: while the run serves its
        recorder, radios and hub, which nothing of the flight depends on."""
        self.ahead = [v.node.endpoint.rejections() for v in self.group.vehicles]
        self.clock.advance_to(t_s)
        self.group.poll_vehicles()
        self.streams += ((d, src[1]) for d, src in self.recorder.drain(DRAIN_ALL))

    def tick(self, t_s: float, relayed: list[tuple[bytes, int]], kills: list[int]) -> StepOut:
        """The step at ``t_s``: its kills, the vehicles' flight unless it came ahead, the hub's
        relays of the step before, the agents' tick; what left the units."""
        flown = self.clock.now_s() >= t_s
        for k in kills:  # killed before this step's flight: it must not have flown
            if flown and self.ahead is not None:
                self.frozen[k] = self.ahead[k - self.units.start]
                self.streams = [(d, j) for d, j in self.streams if j != k]
                self.group.agents[k - self.units.start].vehicle.drain(DRAIN_ALL)
            self.group.kill(k)
        if not flown:
            self.fly(t_s)
        self.ahead = None
        wrapped: dict[int, Datagram] = {}  # one Datagram per relayed datagram: parsed once
        for data, k in relayed:
            self.hub.send(wrapped.setdefault(id(data), Datagram(data)), swarm_address(k))
        self.group.poll_agents()
        return self.out()

    def out(self) -> StepOut:
        frames = []
        while (m := self.radio.recv(0.0)) is not None:
            frames.append(m)
        o = StepOut(plain(self.streams), self.setpoints, self.tracks,
                    plain((d, src[1]) for d, src in self.hub.drain(DRAIN_ALL)), frames)
        self.streams, self.setpoints, self.tracks = [], [], []
        return o

    def rejections(self) -> tuple[list[dict[str, int]], list[dict[str, int]]]:
        vehicles, agents = self.group.rejections()
        if self.ahead is not None:
            vehicles = self.ahead
        return [self.frozen.get(k, v) for k, v in zip(self.units, vehicles, strict=True)], agents

    def close(self) -> None:
        self.group.close()
        self.radio.shutdown()


def serve(conn: Connection, scn: Scenario, units: range) -> None:
    """A worker process: ``units`` of ``scn``, stepped as the run says over ``conn``: ("fly", t),
    ("tick", t, relayed, kills), None to close (answered with the refusals)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's: it scores, then closes us
    served = ServedUnits(scn, units)
    served.group.poll_agents()  # t = 0: each agent's first heartbeat makes its vehicle stream
    conn.send(served.out())
    while (msg := recv(conn)) is not None:
        if msg[0] == "fly":
            served.fly(msg[1])
        else:
            conn.send(served.tick(*msg[1:]))
    conn.send(served.rejections())
    served.close()


class WorkerLostError(Exception):
    """A worker process stopped answering (killed, crashed): its units are lost to the run."""


class WorkerUnits:
    """The run's end of one worker: ``units`` flown in a process of their own, with an address on
    the run's ``net`` for each of their vehicles and agents (what the recorder and the hub see)."""

    def __init__(self, scn: Scenario, units: range, net: MemoryHub):
        self.units = units
        ctx = multiprocessing.get_context("spawn")  # no inherited threads or open files
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=serve, args=(child, scn, units), daemon=True,
                                name=f"swarmlink-units-{units.start + 1}-{units.stop}")
        self.proc.start()
        child.close()
        self.vehicles: dict[int, MemoryTransport] = {k: net.transport(vehicle_address(k))
                                                     for k in units}
        self.swarm: dict[int, MemoryTransport] = {k: net.transport(swarm_address(k))
                                                  for k in units}
        self.kills: list[int] = []
        self.lost = False

    def _lost(self, err: BaseException) -> WorkerLostError:
        self.lost = True
        self.proc.join(1.0)
        return WorkerLostError(f"the worker of units {self.units.start + 1}-{self.units.stop} "
                          f"(pid {self.proc.pid}) stopped: {type(err).__name__}, exit code "
                          f"{self.proc.exitcode}")

    def _send(self, msg: tuple) -> None:
        try:
            self.conn.send(msg)
        except (OSError, EOFError) as err:
            raise self._lost(err) from err

    def fly(self, t_s: float) -> None:
        """Its vehicles fly to ``t_s`` now, ahead of that step."""
        self._send(("fly", t_s))

    def tick(self, t_s: float) -> None:
        """The step at ``t_s``, with what the hub relayed to its agents since the last; its
        answer comes with :meth:`receive`."""
        relayed = plain((d, k) for k, tr in self.swarm.items() for d, _ in tr.drain(DRAIN_ALL))
        self._send(("tick", t_s, relayed, self.kills))
        self.kills = []

    def receive(self) -> StepOut:
        try:
            return recv(self.conn)
        except (OSError, EOFError) as err:
            raise self._lost(err) from err

    def close(self) -> tuple[list[dict[str, int]], list[dict[str, int]]]:
        """Stop the worker; its vehicles' and agents' refusals (none known if it was lost)."""
        counts: tuple[list[dict[str, int]], list[dict[str, int]]] = ([], [])
        if not self.lost:
            try:
                self.conn.send(None)
                if self.conn.poll(CLOSE_WAIT_S):
                    counts = self.conn.recv()
            except (OSError, EOFError) as err:
                log.warning("%s", self._lost(err))
        self.proc.join(CLOSE_WAIT_S)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(CLOSE_WAIT_S)
        self.conn.close()
        for tr in (*self.vehicles.values(), *self.swarm.values()):
            tr.close()
        return counts
