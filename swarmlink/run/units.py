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
from typing import Any, NamedTuple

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


def agent_address(k: int) -> Address:
    """Where unit k's agent talks to its vehicle."""
    return ("agent", k)


def swarm_address(k: int) -> Address:
    """Where unit k's agent hears the swarm hub."""
    return ("agent-swarm", k)


def to_vehicle(dst: Address) -> bool:
    """A datagram to a vehicle: an agent's setpoint or heartbeat, which the tlog records."""
    return isinstance(dst, tuple) and dst[0] == "vehicle"


WORKER_AGENT_COST = 1.1  # an agent in a worker against one in the run (its relays: pickled, put)


def agent_share(n: int) -> float:
    """A unit's agent's share of its work in a fast step, its vehicle's the rest: an agent handles
    its peers' messages, so the share grows with N. Fitted to the timed parts of 60 sim s: 0.49
    at the default's 12 units (one process, 2026-12-21), 0.55 at 100 (2 workers). Since the
    agents' laws went to plain numbers the shares read 0.34 and 0.50; refit to them (and serving
    to 3.3 and 45), the model picked 5/52 at 100 units, which ran 15 % slower than the 11/50 these
    give, and 4/5 at 12, no faster than 4/6: it underrates a worker's share of the pipe
    (docs/architecture.md §4). These stand until the model counts that."""
    return min(0.6, 0.49 + 0.06 * (n - 12) / 88)


def serve_units(n: int) -> float:
    """What the run's own process does beside its units (the recorder, the radios, the hub), in
    units' worth of vehicle and agent work: fitted to the timed parts of 60 sim s with 2 workers,
    2.5 at the default's 12 units and 38 at ``bench/swarm_100_local.toml``'s 100; the radio
    medium and the hub grow faster than N. Only the wall time depends on it, never an output."""
    return 0.103 * n**1.283


class Span(NamedTuple):
    """One process's units: those whose vehicles it flies, those whose agents it ticks."""

    vehicles: range
    agents: range


def spans(n: int, workers: int) -> list[Span]:
    """``n`` units over ``workers`` processes, the first the run's own, in contiguous spans: of
    every split whose run flies no more vehicles than a worker, the one whose step
    :func:`step_units` models shortest (the first found of equals). The agents of units whose
    vehicles fly in the first worker talk to them through the pipe."""
    if workers == 1:
        return [Span(range(n), range(n))]
    rest = workers - 1
    best: tuple[float, int, int] | None = None
    for xa in range(1, n - rest + 1):
        for xv in range(min(xa, (n - xa) // rest) + 1):  # no more than the smallest worker's
            cost = step_units(n, xv, xa, rest)
            if best is None or cost < best[0] - 1e-9:
                best = (cost, xv, xa)
    assert best is not None
    _, xv, xa = best
    size, extra = divmod(n - xa, rest)
    bounds = [0, xa]
    for w in range(rest):
        bounds.append(bounds[-1] + size + (w < extra))
    agents = [range(lo, hi) for lo, hi in itertools.pairwise(bounds)]
    vehicles = [range(xv), range(xv, bounds[2]), *agents[2:]]
    return [Span(vs, ag) for vs, ag in zip(vehicles, agents, strict=True)]


def step_units(n: int, xv: int, xa: int, rest: int) -> float:
    """A fast step's wall, in units' worth of work, with the run flying ``xv`` vehicles and
    ticking ``xa`` agents and ``rest`` workers the others (docs/architecture.md §4). Each worker
    flies ahead while the run serves (:func:`serve_units`); the run then flies its own vehicles
    and waits for the workers' flight before its agents tick, while each worker ticks its own as
    soon as its flight is done and the step has begun:

        run:      max(serving + own flight, the workers' flight) + own agents
        worker w: max(its flight, serving) + its agents

    and the step lasts the longer. Only the wall time depends on it, never an output."""
    a, s = agent_share(n), serve_units(n)
    v = 1.0 - a
    a_worker = a * WORKER_AGENT_COST  # a worker's agent also costs its relays through the pipe
    size, extra = divmod(n - xa, rest)
    agents = [size + (w < extra) for w in range(rest)]
    flights = [(agents[0] + xa - xv) * v, *(k * v for k in agents[1:])]
    run = max(s + xv * v, max(flights)) + xa * a
    return max(run, *(max(f, s) + k * a_worker for f, k in zip(flights, agents, strict=True)))


class UnitGroup:
    """The vehicles and agents of a :class:`Span`: each vehicle streams to its agent and to
    :data:`RECORDER`, each agent sends the swarm to :data:`HUB` and its radio's position on
    ``wire``; ``track(k)`` takes unit k's tick records. An agent whose vehicle flies elsewhere
    talks to its address on ``net``, which the run carries to the vehicle and back."""

    def __init__(self, scn: Scenario, span: Span, clock: StepClock, net: MemoryHub,
                 wire: MemoryCanNetwork, track: Callable[[int], Callable[[TickRecord], None]]):
        self.span = span
        nodes = build.vehicles(scn, clock, (RECORDER,), span.vehicles)
        self.vehicles = [VehicleLoop(v, net.transport(vehicle_address(k)))
                         for k, v in zip(span.vehicles, nodes, strict=True)]
        self.agents = [
            AgentLoop(agent, net.transport(agent_address(k)), vehicle_address(k),
                      net.transport(swarm_address(k)), HUB, wire.bus(receive=()),
                      FollowClock(clock), track(k))
            for k, agent in zip(span.agents, build.agents(scn, span.agents), strict=True)
        ]  # fmt: skip
        self.dead: set[int] = set()

    def poll_vehicles(self) -> None:
        for k, v in zip(self.span.vehicles, self.vehicles, strict=True):
            if k not in self.dead:
                v.poll()

    def poll_agents(self) -> None:
        for a in self.agents:
            a.poll()

    def kill(self, unit: int) -> None:
        """The unit's vehicle stops (a dead SITL): no more datagrams, none taken."""
        self.dead.add(unit)
        if unit in self.span.vehicles:
            self.vehicles[unit - self.span.vehicles.start].close()

    def rejections(self) -> tuple[dict[int, dict[str, int]], dict[int, dict[str, int]]]:
        """(each vehicle's, each agent's) refusals so far, by unit."""
        return ({k: v.node.endpoint.rejections() for k, v in zip(self.span.vehicles, self.vehicles,
                                                                   strict=True)},
                {k: a.rejections() for k, a in zip(self.span.agents, self.agents, strict=True)})

    def close(self) -> None:
        for k, v in zip(self.span.vehicles, self.vehicles, strict=True):
            if k not in self.dead:
                v.close()
        for a in self.agents:
            a.close()


@dataclass
class Flown:
    """What a worker's vehicles sent in a flight, each in send order, as (datagram, unit)."""

    streams: list[tuple[bytes, int]]  # to the recorder
    to_agents: list[tuple[bytes, int]]  # to agents in the run's process


@dataclass
class StepOut:
    """What left a worker's agents in one step for the rest of the run, each in send order."""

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

    def __init__(self, scn: Scenario, span: Span):
        self.span = span
        self.setpoints: list[bytes] = []
        self.tracks: list[tuple[int, TickRecord]] = []
        self.clock = StepClock()
        net = MemoryHub(tap=self._tap)
        wire = MemoryCanNetwork()
        self.group = UnitGroup(scn, span, self.clock, net, wire, self._track)
        self.recorder, self.hub = net.transport(RECORDER), net.transport(HUB)
        self.radio = wire.bus()  # every frame its agents send
        #: the agents in the run's process whose vehicles fly here: their addresses here
        self.remote_agents = {k: net.transport(agent_address(k))
                              for k in span.vehicles if k not in span.agents}
        self._remote_addresses = {agent_address(k) for k in self.remote_agents}
        #: each vehicle's refusals before the flight ahead whose tick has not come (the run may
        #: stop first: then that flight never happened); a vehicle killed after one keeps them
        self.ahead: dict[int, dict[str, int]] = {}
        self.frozen: dict[int, dict[str, int]] = {}

    def _tap(self, data: bytes, src: Address, dst: Address) -> None:
        """What its agents send their vehicles, for the tlog; the run's agents' the run has."""
        if to_vehicle(dst) and src not in self._remote_addresses:
            self.setpoints.append(bytes(data))

    def _track(self, k: int) -> Callable[[TickRecord], None]:
        return lambda record: self.tracks.append((k, record))

    def fly(self, t_s: float, to_vehicles: list[tuple[bytes, int]]) -> Flown:
        """The vehicles fly to ``t_s`` ahead of the agents' tick there, with what the run's
        agents sent them: while the run serves its recorder, radios and hub, which nothing of
        the flight depends on."""
        self.ahead = self.group.rejections()[0]
        for data, k in to_vehicles:
            self.remote_agents[k].send(data, vehicle_address(k))
        self.clock.advance_to(t_s)
        self.group.poll_vehicles()
        to_agents = [(d, k) for k, tr in self.remote_agents.items() for d, _ in tr.drain(DRAIN_ALL)]
        return Flown(plain((d, src[1]) for d, src in self.recorder.drain(DRAIN_ALL)),
                     plain(to_agents))

    def tick(self, relayed: list[tuple[bytes, int]], kills: list[int]) -> StepOut:
        """The step its vehicles flew ahead into: the units killed since (that flight never
        happened for them: the run drops what they sent in it), the hub's relays of the step
        before, the agents' tick; what left the agents."""
        for k in kills:
            if k in self.span.vehicles:
                self.frozen[k] = self.ahead[k]
            if k in self.span.agents:
                self.group.agents[k - self.span.agents.start].vehicle.drain(DRAIN_ALL)
            self.group.kill(k)
        self.ahead = {}
        wrapped: dict[int, Datagram] = {}  # one Datagram per relayed datagram: parsed once
        for data, k in relayed:
            self.hub.send(wrapped.setdefault(id(data), Datagram(data)), swarm_address(k))
        self.group.poll_agents()
        frames = []
        while (m := self.radio.recv(0.0)) is not None:
            frames.append(m)
        out = StepOut(self.setpoints, self.tracks,
                      plain((d, src[1]) for d, src in self.hub.drain(DRAIN_ALL)), frames)
        self.setpoints, self.tracks = [], []
        return out

    def rejections(self) -> tuple[dict[int, dict[str, int]], dict[int, dict[str, int]]]:
        vehicles, agents = self.group.rejections()
        return {**vehicles, **self.ahead, **self.frozen}, agents

    def close(self) -> None:
        self.group.close()
        self.radio.shutdown()
        for tr in self.remote_agents.values():
            tr.close()


def serve(conn: Connection, scn: Scenario, span: Span) -> None:
    """A worker process: ``span`` of ``scn``, stepped as the run says over ``conn``: ("fly", t,
    to_vehicles), answered with :class:`Flown`; ("tick", relayed, kills), answered with
    :class:`StepOut`; None to close, answered with the refusals."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's: it scores, then closes us
    served = ServedUnits(scn, span)
    conn.send(served.tick([], []))  # t = 0: each agent's first heartbeat makes its vehicle stream
    while (msg := recv(conn)) is not None:
        conn.send(served.fly(*msg[1:]) if msg[0] == "fly" else served.tick(*msg[1:]))
    conn.send(served.rejections())
    served.close()


class WorkerLostError(Exception):
    """A worker process stopped answering (killed, crashed): its units are lost to the run."""


class WorkerUnits:
    """The run's end of one worker: a :class:`Span` flown in a process of its own, with an address
    on the run's ``net`` for each of its vehicles and agents (what the recorder, the hub and the
    run's agents of its vehicles see)."""

    def __init__(self, scn: Scenario, span: Span, net: MemoryHub):
        self.span = span
        self.units = sorted(set(span.vehicles) | set(span.agents))
        ctx = multiprocessing.get_context("spawn")  # no inherited threads or open files
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=serve, args=(child, scn, span), daemon=True,
                                name=f"swarmlink-units-{self.units[0] + 1}-{self.units[-1] + 1}")
        self.proc.start()
        child.close()
        self.vehicles: dict[int, MemoryTransport] = {k: net.transport(vehicle_address(k))
                                                     for k in span.vehicles}
        self.swarm: dict[int, MemoryTransport] = {k: net.transport(swarm_address(k))
                                                  for k in span.agents}
        #: its vehicles whose agents tick in the run's process: what those send them waits here
        self.remote = [k for k in span.vehicles if k not in span.agents]
        self.kills: list[int] = []
        self.lost = False

    def _lost(self, err: BaseException) -> WorkerLostError:
        self.lost = True
        self.proc.join(1.0)
        return WorkerLostError(f"the worker of units {self.units[0] + 1}-{self.units[-1] + 1} "
                               f"(pid {self.proc.pid}) stopped: {type(err).__name__}, exit code "
                               f"{self.proc.exitcode}")

    def _send(self, msg: tuple) -> None:
        try:
            self.conn.send(msg)
        except (OSError, EOFError) as err:
            raise self._lost(err) from err

    def fly(self, t_s: float) -> None:
        """Its vehicles fly to ``t_s`` now, ahead of that step, with what the run's agents sent
        them; what they sent comes with :meth:`receive`."""
        sent = plain((d, k) for k in self.remote for d, _ in self.vehicles[k].drain(DRAIN_ALL))
        self._send(("fly", t_s, sent))

    def tick(self) -> None:
        """The step it flew ahead into, with what the hub relayed to its agents since the last
        and the units killed since; its answer comes with :meth:`receive`."""
        relayed = plain((d, k) for k, tr in self.swarm.items() for d, _ in tr.drain(DRAIN_ALL))
        self._send(("tick", relayed, self.kills))
        self.kills = []

    def receive(self) -> Any:
        try:
            return recv(self.conn)
        except (OSError, EOFError) as err:
            raise self._lost(err) from err

    def close(self) -> tuple[dict[int, dict[str, int]], dict[int, dict[str, int]]]:
        """Stop the worker; its vehicles' and agents' refusals (none known if it was lost)."""
        counts: tuple[dict[int, dict[str, int]], dict[int, dict[str, int]]] = ({}, {})
        if not self.lost:
            try:
                self.conn.send(None)
                # answers the run did not read come first: a flight ahead it did not use, a
                # tick it stopped waiting for (Ctrl-C)
                while self.conn.poll(CLOSE_WAIT_S):
                    if not isinstance(answer := self.conn.recv(), Flown | StepOut):
                        counts = answer
                        break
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
