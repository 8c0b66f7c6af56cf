"""fast mode: every part's I/O loop in this process, polled in a fixed order on one step clock.

The loops are the ones sitl mode's processes serve (:class:`VehicleLoop`, :class:`AgentLoop`,
:class:`HubLoop`, :class:`RadioLoop`, and the recorder's :class:`StreamRecorder`); here their
transports are in-memory links (:class:`MemoryHub` for MAVLink datagrams, a
:class:`MemoryCanNetwork` for the radio layer) and their clocks one :class:`StepClock`. Each step
of one controller period: the vehicles fly to the new time, the recorder reads their streams, the
agents tick, the radios tick, the hub relays. One thread, a fixed order: a seed fixes the outcome,
byte for byte.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarmlink.adapters.can.bus import MemoryCanNetwork
from swarmlink.adapters.mavlink.transport import Address, MemoryHub
from swarmlink.parts.agent.loop import AgentLoop
from swarmlink.parts.clock import FollowClock, StepClock
from swarmlink.parts.hub.loop import RECEIVES as HUB_RECEIVES
from swarmlink.parts.hub.loop import HubLoop
from swarmlink.parts.hub.relay import HubConfig, SwarmHub
from swarmlink.parts.radio import host
from swarmlink.parts.radio.loop import RadioLoop
from swarmlink.parts.vehicle.loop import VehicleLoop
from swarmlink.run import build
from swarmlink.run.interrupts import raise_pending, signal_name
from swarmlink.run.outputs import Progress, write_outputs
from swarmlink.run.recording import Recorder, StreamRecorder
from swarmlink.run.scoring import lost_units, outcome, sum_counts
from swarmlink.scenario import Scenario

HUB: Address = "hub"
RECORDER: Address = "recorder"


def vehicle_address(k: int) -> Address:
    return ("vehicle", k)


class FastSwarm:
    """Every part of the scenario in this process over in-memory links, lock-stepped."""

    def __init__(self, scn: Scenario, recorder: Recorder, timed: bool = False):
        self.scn, self.rec = scn, recorder
        #: ``timed``: wall seconds spent in each part's loops so far (benchmarks: where time goes)
        self.part_s: dict[str, float] | None = None
        self.clock = StepClock()
        self.net = net = MemoryHub(tap=self._tap)
        wire = MemoryCanNetwork()
        n = scn.n_units
        nodes = build.vehicles(scn, self.clock, outs=(RECORDER,))
        self.vehicles = [VehicleLoop(v, net.transport(vehicle_address(k))) for k, v in enumerate(nodes)]
        self.recorder = StreamRecorder(recorder, net.transport(RECORDER),
                                       {vehicle_address(k): k for k in range(n)}, self.clock)
        self.agents = [
            AgentLoop(agent, net.transport(("agent", k)), vehicle_address(k),
                      net.transport(("agent-swarm", k)), HUB, wire.bus(receive=()),
                      FollowClock(self.clock), recorder.track(k))
            for k, agent in enumerate(build.agents(scn))
        ]  # fmt: skip
        self.radio = RadioLoop(host.swarm_router(scn), wire.bus(receive=host.RECEIVES), self.clock,
                               host.TICK_S, record=recorder.can_log.on_frame)
        self.hub = HubLoop(SwarmHub(HubConfig.from_scenario(scn)), net.transport(HUB),
                           wire.bus(receive=HUB_RECEIVES), self.clock)
        self.dead: set[int] = set()
        self.network_dead = False
        #: one step, in this order: the vehicles fly, the recorder reads them, agents, radios, hub
        self._parts: tuple[tuple[str, Callable[[], object]], ...] = (
            ("vehicles", self._poll_vehicles), ("recorder", self.recorder.poll),
            ("agents", self._poll_agents), ("radio", self.radio.poll), ("hub", self._poll_hub),
        )
        if timed:
            self.part_s = dict.fromkeys((name for name, _ in self._parts), 0.0)
        for a in self.agents:  # t = 0: each agent's first heartbeat makes its vehicle stream to it
            a.poll()

    @property
    def t_s(self) -> float:
        return self.clock.now_s()

    def _tap(self, data: bytes, src: Address, dst: Address) -> None:
        """What the agents send their vehicles goes into the tlog too (one process sees it)."""
        if isinstance(dst, tuple) and dst[0] == "vehicle":
            self.rec.setpoint(data, self.clock.now_s())

    def step(self) -> None:
        self.clock.advance(1.0 / self.scn.controller.rate_hz)
        t = self.part_s
        for part, poll in self._parts:
            if t is None:
                poll()
            else:
                t0 = time.perf_counter()
                poll()
                t[part] += time.perf_counter() - t0

    def _poll_vehicles(self) -> None:
        for k, v in enumerate(self.vehicles):
            if k not in self.dead:
                v.poll()

    def _poll_agents(self) -> None:
        for a in self.agents:
            a.poll()

    def _poll_hub(self) -> None:
        if not self.network_dead:
            self.hub.poll()

    def kill(self, unit: int) -> None:
        """The unit's vehicle stops (a dead SITL): no more datagrams, none taken."""
        self.dead.add(unit)
        self.vehicles[unit].close()

    def kill_network(self) -> None:
        """The swarm network stops (a dead hub): what the agents send it vanishes from now on.
        Its counters up to here stay readable."""
        self.network_dead = True
        self.hub.close()

    def run(self, progress: Callable[[float, int], None] | None = None) -> float:
        limit = self.scn.time_limit_s
        while self.t_s < limit - 1e-9:
            self.step()
            raise_pending()
            if progress is not None:
                progress(self.t_s, self.rec.landed_count())
            if self.rec.done(self.dead):
                break
        return self.t_s

    def close(self) -> None:
        for k, v in enumerate(self.vehicles):
            if k not in self.dead:
                v.close()
        for a in self.agents:
            a.close()
        self.radio.close()
        if not self.network_dead:
            self.hub.close()
        self.recorder.close()


def run_fast(scn: Scenario, out_dir: Path, progress: bool = True,
             warnings: Sequence[str] = ()) -> dict[str, Any]:
    """Run ``scn`` in fast mode; Ctrl-C (or SIGTERM, SIGHUP: :class:`Interrupted`) stops it where
    it is, scored and written as recorded."""
    rec = Recorder(out_dir, scn)
    swarm = FastSwarm(scn, rec)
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
        "sitl": sum_counts(v.node.endpoint.rejections() for v in swarm.vehicles),
        "agent": sum_counts(a.rejections() for a in swarm.agents),
        "hub": hub.rejections(),
        "radio": {"undecodable": rec.can_log.undecodable},
    }
    result = outcome(scn, rec, hub, duration, lost, interrupted, warnings, rejected)
    write_outputs(scn, rec, result, out_dir)
    return result
