"""fast mode: every part's I/O loop polled in a fixed order on one step clock, in this process or,
for the units' vehicles and agents, in worker processes beside it.

The loops are the ones sitl mode's processes serve (:class:`VehicleLoop`, :class:`AgentLoop`,
:class:`HubLoop`, :class:`RadioLoop`, and the recorder's :class:`StreamRecorder`); here their
transports are in-memory links (:class:`MemoryHub` for MAVLink datagrams, a
:class:`MemoryCanNetwork` for the radio layer) and their clocks one :class:`StepClock`. Each step
of one controller period: the vehicles fly to the new time, the agents tick, the recorder reads
the vehicles' streams, the radios tick, the hub relays. A fixed order: a seed fixes the outcome,
byte for byte, with one process or several (:mod:`swarmlink.run.units`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarmlink.adapters.can.bus import MemoryCanNetwork
from swarmlink.adapters.mavlink.transport import Address, MemoryHub
from swarmlink.errors import ParameterError
from swarmlink.parts.clock import StepClock
from swarmlink.parts.hub.loop import RECEIVES as HUB_RECEIVES
from swarmlink.parts.hub.loop import HubLoop
from swarmlink.parts.hub.relay import HubConfig, SwarmHub
from swarmlink.parts.radio import host
from swarmlink.parts.radio.loop import RadioLoop
from swarmlink.run.interrupts import raise_pending, signal_name
from swarmlink.run.outputs import Progress, write_outputs
from swarmlink.run.recording import Recorder, StreamRecorder
from swarmlink.run.scoring import lost_units, outcome, sum_counts
from swarmlink.run.units import (
    HUB,
    RECORDER,
    Flown,
    StepOut,
    UnitGroup,
    WorkerLostError,
    WorkerUnits,
    agent_address,
    spans,
    to_vehicle,
    vehicle_address,
)
from swarmlink.scenario import Scenario

__all__ = ["HUB", "RECORDER", "FastSwarm", "run_fast", "vehicle_address"]

log = logging.getLogger(__name__)


class FastSwarm:
    """Every part of the scenario over in-memory links, lock-stepped: in this process, or with
    ``workers`` > 1 most of the units' vehicles and agents in worker processes
    (:mod:`swarmlink.run.units`), with the same outputs byte for byte."""

    def __init__(self, scn: Scenario, recorder: Recorder, timed: bool = False, workers: int = 1):
        if not 1 <= workers <= scn.n_units:
            raise ParameterError(f"workers must be 1 to the number of units ({scn.n_units}), "
                                 f"got {workers}")
        self.scn, self.rec = scn, recorder
        #: ``timed``: wall seconds spent in each part's loops so far (benchmarks: where time goes)
        self.part_s: dict[str, float] | None = None
        self.clock = StepClock()
        self.net = net = MemoryHub(tap=self._tap)
        self._setpoints: list[bytes] = []  # this step's, for the tlog after the vehicles' streams
        wire = MemoryCanNetwork()
        n = scn.n_units
        own, *others = spans(n, workers)
        self.workers = [WorkerUnits(scn, span, net) for span in others]  # they start meanwhile
        self.units = UnitGroup(scn, own, self.clock, net, wire, recorder.track)
        self.vehicles, self.agents = self.units.vehicles, self.units.agents  # this process's
        self.recorder = StreamRecorder(recorder, net.transport(RECORDER),
                                       {vehicle_address(k): k for k in range(n)}, self.clock)
        self.radio = RadioLoop(host.swarm_router(scn), wire.bus(receive=host.RECEIVES), self.clock,
                               host.TICK_S, record=recorder.can_log.on_frame)
        self.hub = HubLoop(SwarmHub(HubConfig.from_scenario(scn)), net.transport(HUB),
                           wire.bus(receive=HUB_RECEIVES), self.clock)
        self._worker_bus = wire.bus(receive=())  # the workers' agents' radio positions
        self.dead: set[int] = set()
        self.network_dead = False
        self._ahead = False  # the workers' vehicles have flown the next step already
        #: each worker's (vehicles', agents') refusals by unit, read when it closes
        self._worker_counts: list[tuple[dict[int, dict[str, int]], dict[int, dict[str, int]]]] = []
        #: one step, in this order: the vehicles fly (a worker's flew ahead), the agents tick (a
        #: worker's beside this process's), the recorder reads the vehicles, the radios, the hub
        parts: list[tuple[str, Callable[[], object]]] = [("vehicles", self.units.poll_vehicles)]
        if self.workers:
            parts.append(("flown", self._flown))
        parts.append(("agents", self.units.poll_agents))
        if self.workers:
            parts.append(("workers", self._from_workers))
        parts.append(("recorder", self._record))
        if self.workers:
            parts.append(("ahead", self._fly_ahead))
        parts += [("radio", self.radio.poll), ("hub", self._poll_hub)]
        self._parts = tuple(parts)
        if timed:
            self.part_s = dict.fromkeys((name for name, _ in self._parts), 0.0)
        self.units.poll_agents()  # t = 0: each agent's first heartbeat makes its vehicle stream
        self._from_workers()  # (a worker's agents send theirs unasked)
        self._record()
        self._fly_ahead()

    @property
    def t_s(self) -> float:
        return self.clock.now_s()

    def _tap(self, data: bytes, src: Address, dst: Address) -> None:
        """What the agents send their vehicles goes into the tlog too (one process sees it)."""
        if to_vehicle(dst):
            self._setpoints.append(data)

    @property
    def dt_s(self) -> float:
        """One step: a controller period."""
        return 1.0 / self.scn.controller.rate_hz

    def goes_on(self) -> bool:
        """Whether :meth:`run` steps again: time is left and some unit is still flying."""
        return self.t_s < self.scn.time_limit_s - 1e-9 and not self.rec.done(self.dead)

    def step(self) -> None:
        t_s = self.clock.advance(self.dt_s)
        if not self._ahead:  # the run had not meant to go on: the flight comes now
            self._to_workers(lambda w: w.fly(t_s))
        self._ahead = False
        self._to_workers(WorkerUnits.tick)
        t = self.part_s
        for part, poll in self._parts:
            if t is None:
                poll()
            else:
                t0 = time.perf_counter()
                poll()
                t[part] += time.perf_counter() - t0

    def _to_workers(self, send: Callable[[WorkerUnits], None]) -> None:
        for w in self.workers:
            if not w.lost:
                try:
                    send(w)
                except WorkerLostError as err:
                    self._lost(w, err)

    def _lost(self, w: WorkerUnits, err: WorkerLostError) -> None:
        """Its units are lost, as a killed process's are in sitl mode; the others fly on."""
        log.error("%s; its units are lost", err)
        self.dead.update(w.units)

    def _receive(self, w: WorkerUnits) -> Any:
        if w.lost:
            return None
        try:
            return w.receive()
        except WorkerLostError as err:
            self._lost(w, err)
            return None

    def _flown(self) -> None:
        """The workers' flight, after this process's vehicles' in unit order: their streams to
        the recorder, what they sent agents of this process; none of a unit killed since."""
        for w in self.workers:
            flown: Flown | None = self._receive(w)
            if flown is None:
                continue
            for data, k in flown.streams:
                if k not in self.dead:
                    w.vehicles[k].send(data, RECORDER)
            for data, k in flown.to_agents:
                if k not in self.dead:
                    w.vehicles[k].send(data, agent_address(k))

    def _fly_ahead(self) -> None:
        """The workers' vehicles fly the next step now, while this process serves the radios and
        the hub, if the run goes on."""
        if self.goes_on():
            t_next = self.t_s + self.dt_s  # as StepClock.advance adds
            self._to_workers(lambda w: w.fly(t_next))
            self._ahead = True

    def _from_workers(self) -> None:
        """The workers' agents' tick, fed on after this process's agents' in unit order: their
        setpoints to the tlog, their tick records, what they sent the hub and the radio medium."""
        for w in self.workers:
            out: StepOut | None = self._receive(w)
            if out is None:
                continue
            self._setpoints += out.setpoints
            self.rec.tracks += out.tracks
            for data, k in out.to_hub:
                w.swarm[k].send(data, HUB)
            for m in out.frames:
                self._worker_bus.send(m)

    def _record(self) -> None:
        """The vehicles' streams of this step into the tlog, then what the agents sent them."""
        self.recorder.poll()
        now = self.clock.now_s()
        for data in self._setpoints:
            self.rec.setpoint(data, now)
        self._setpoints.clear()

    def _poll_hub(self) -> None:
        if not self.network_dead:
            self.hub.poll()

    def kill(self, unit: int) -> None:
        """The unit's vehicle stops (a dead SITL): no more datagrams, none taken."""
        self.dead.add(unit)
        self.units.kill(unit)
        for w in self.workers:
            if unit in w.units:
                w.kills.append(unit)

    def kill_network(self) -> None:
        """The swarm network stops (a dead hub): what the agents send it vanishes from now on.
        Its counters up to here stay readable."""
        self.network_dead = True
        self.hub.close()

    def run(self, progress: Callable[[float, int], None] | None = None) -> float:
        while self.goes_on():
            self.step()
            raise_pending()
            if progress is not None:
                progress(self.t_s, self.rec.landed_count())
        return self.t_s

    def rejections(self) -> dict[str, dict[str, int]]:
        """What the vehicles and the agents refused, summed over the units (the workers' when
        they close: call after :meth:`close`)."""
        vehicles, agents = self.units.rejections()
        for v, a in self._worker_counts:
            vehicles |= v
            agents |= a
        return {"sitl": sum_counts(vehicles.values()), "agent": sum_counts(agents.values())}

    def close(self) -> None:
        self.units.close()
        self._worker_counts = [w.close() for w in self.workers]
        self.radio.close()
        if not self.network_dead:
            self.hub.close()
        self.recorder.close()
        self._worker_bus.shutdown()


def run_fast(scn: Scenario, out_dir: Path, progress: bool = True,
             warnings: Sequence[str] = (), workers: int = 1) -> dict[str, Any]:
    """Run ``scn`` in fast mode (``workers`` processes stepping its units); Ctrl-C (or SIGTERM,
    SIGHUP: :class:`Interrupted`) stops it where it is, scored and written as recorded."""
    rec = Recorder(out_dir, scn)
    swarm = FastSwarm(scn, rec, workers=workers)
    bar = Progress(scn, progress)
    interrupted: str | None = None
    try:
        duration = swarm.run(bar)
    except KeyboardInterrupt as stop:  # Ctrl-C: stop here; score and write what was recorded
        interrupted, duration = signal_name(stop), swarm.t_s
    finally:
        bar.close()
        swarm.close()
        rec.close()
    lost = lost_units(rec, swarm.dead)
    hub = swarm.hub.counters()
    rejected = {
        **swarm.rejections(),
        "hub": hub.rejections(),
        "radio": {"undecodable": rec.can_log.undecodable},
    }
    result = outcome(scn, rec, hub, duration, lost, interrupted, warnings, rejected)
    write_outputs(scn, rec, result, out_dir)
    return result
