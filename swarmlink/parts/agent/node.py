"""One unit's agent, sans-I/O: its MAVLink endpoint and its formation controller wired together.

Feed it bytes with :meth:`Agent.on_vehicle` / :meth:`Agent.on_swarm`, call :meth:`Agent.tick` at
``rate_hz`` of its clock, send what comes back; :class:`~swarmlink.parts.agent.loop.AgentLoop`
does that over real or in-memory transports. Peers are known only through the swarm network; the
stage rule with unheard peers is :meth:`swarmlink.laws.formation.Formation.update_stage`'s.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import can

from swarmlink.adapters.can import clamp, encode
from swarmlink.adapters.contracts import SetpointKind, TickRecord
from swarmlink.errors import ContourError
from swarmlink.laws.formation import Stage
from swarmlink.parts.agent.config import AgentConfig
from swarmlink.parts.agent.controller import Controller, Fix
from swarmlink.parts.agent.endpoint import (
    AgentEndpoint,
    OwnLanded,
    OwnParam,
    OwnPosition,
    PeerPosition,
    PeerReference,
    PeerStage,
)
from swarmlink.scenario.schema import auto_guard_m

log = logging.getLogger(__name__)

RADIO_POSITION_PERIOD_S = 1.0  # the unit's position to the RF medium, as its radio's
#: what the vehicle says of GUARD_PARAMS sets the guard only this long after the release: the
#: reference has moved little by then (≤ 0.8 airspeed × 5 s), later the formation is under way
GUARD_SETTLE_S = 5.0
#: what guard_m = "auto" asks the vehicle (schema.auto_guard_m): its orbit, and whether it glides
#: onto its point (our SITL's parameter; another autopilot's silence means it circles down)
GUARD_PARAMS = ("ORBIT_RADIUS_M", "FINAL_GLIDE")


@dataclass
class TickOutput:
    to_vehicle: list[bytes] = field(default_factory=list)
    to_swarm: list[bytes] = field(default_factory=list)
    to_can: list[can.Message] = field(default_factory=list)
    record: TickRecord | None = None


class Agent:
    def __init__(self, cfg: AgentConfig):
        self.cfg = cfg
        self.endpoint = AgentEndpoint(cfg.system_id, len(cfg.assignment), cfg.airspeed_m_s,
                                      cfg.signing)
        self.controller = Controller(cfg)
        self._next_radio_s = 0.0
        self._guard_params: dict[str, float] = {}  # what the vehicle said of GUARD_PARAMS
        if cfg.guard_from_vehicle:  # guard_m = "auto": inset by how the vehicle lands
            for name in GUARD_PARAMS:
                self.endpoint.ask_param(name)

    @property
    def own(self) -> Fix | None:
        return self.controller.own

    @property
    def stage(self) -> int:
        return self.controller.stage

    def hello(self) -> bytes:
        """A heartbeat for the vehicle: an autopilot streams to whoever talks to it."""
        return self.endpoint.heartbeat(self.stage)

    def on_vehicle(self, data: bytes, now_s: float) -> None:
        """A datagram from the own vehicle."""
        for ev in self.endpoint.from_vehicle(data, now_s):
            if isinstance(ev, OwnPosition):
                self.controller.own_position(ev.position, now_s)
            elif isinstance(ev, OwnLanded):
                # the vehicle's own word, not a height: a glider floats in ground effect below
                # half a metre for seconds, and without setpoints it would fly off in failsafe
                self.controller.landed = True
            elif isinstance(ev, OwnParam):
                self._vehicle_param(ev.name, ev.value, now_s)

    def _guard_open(self, now_s: float) -> bool:
        """Whether the guard may still change: soon after the release, all still gathering."""
        c = self.controller
        early = c.released_s is None or now_s - c.released_s <= GUARD_SETTLE_S
        return early and bool((c.form.stage == Stage.COHESIVE).all())

    def _vehicle_param(self, name: str, value: float, now_s: float) -> None:
        if name not in GUARD_PARAMS or not self.cfg.guard_from_vehicle or not math.isfinite(value):
            return
        if not self._guard_open(now_s):
            if self._guard_params.get(name) != value:  # once per change, not per PARAM_VALUE
                log.warning("unit %d: its vehicle's %s is now %g; the areas stay inset by %g m "
                            "(set it before the release)", self.cfg.system_id, name, value,
                            self.cfg.controller.guard_m)
            self._guard_params[name] = value  # nothing settles the guard any more
            return
        self._guard_params[name] = value
        if not self.endpoint.pending_params:  # both answered
            self._settle_guard()

    def _settle_guard(self) -> None:
        """The guard from what the vehicle said of how it lands (docs/theory.md §17); without its
        orbit, the scenario's estimate stands."""
        got, unit, was = self._guard_params, self.cfg.system_id, self.cfg.controller.guard_m
        if "ORBIT_RADIUS_M" not in got:
            log.warning("unit %d: no ORBIT_RADIUS_M from its vehicle; the areas stay inset by "
                        "%g m", unit, was)
            return
        final = got.get("FINAL_GLIDE", 0.0) >= 0.5  # an autopilot without ours circles down
        guard = auto_guard_m(got["ORBIT_RADIUS_M"], final, self.cfg.controller.output)
        if math.isclose(guard, was, abs_tol=1e-3):
            return
        try:
            cfg = self.cfg.with_guard(guard)
        except ContourError as err:
            log.warning("unit %d: an inset of %g m fails (%s); kept %g m", unit, guard, err, was)
            return
        self.cfg = cfg
        self.controller.use_config(cfg)
        log.warning("unit %d: its vehicle flies %g m orbits, %s a final glide: the areas are inset "
                    "by %g m, not the scenario's %g m", unit, got["ORBIT_RADIUS_M"],
                    "with" if final else "without", guard, was)

    def on_swarm(self, data: bytes, now_s: float) -> None:
        """A datagram from the swarm network: peers' positions, references and stages."""
        c = self.controller
        for ev in self.endpoint.from_swarm(data):
            if isinstance(ev, PeerPosition):
                c.peer_position(ev.unit, ev.position, now_s)
            elif isinstance(ev, PeerReference):
                c.peer_reference(ev.unit, ev.target, now_s)
            elif isinstance(ev, PeerStage):
                c.peer_said_stage(ev.unit, ev.stage, now_s)

    def tick(self, now_s: float) -> TickOutput:
        ep, c = self.endpoint, self.controller
        out = TickOutput(to_swarm=ep.to_swarm(now_s, c.stage))
        if c.own is None:
            return out
        if ep.pending_params and not self._guard_open(now_s):  # asked long enough
            ep.pending_params.clear()
            self._settle_guard()
        out.to_vehicle += ep.commands(now_s)
        d = c.step(now_s)
        if d.stage_changed:
            out.to_swarm.append(ep.heartbeat(c.stage))  # the switch spreads at once
        if ep.reference_due(now_s):  # peers reckon with our reference point
            out.to_swarm.append(ep.reference(c.reference_target()))
        if now_s >= self._next_radio_s:
            out.to_can.append(self._radio_position(d.own_z, c.own.alt_m, now_s))
            self._next_radio_s = now_s + RADIO_POSITION_PERIOD_S
        if d.target is not None:
            out.to_vehicle.append(ep.setpoint(d.target))
        elif d.kind == SetpointKind.HOLD and ep.last_setpoint is not None:
            out.to_vehicle.append(ep.last_setpoint)
        out.record = d.record
        return out

    def _radio_position(self, z: complex, alt_m: float, now_s: float) -> can.Message:
        """RADIO_POSITION of this unit's radio (node id = system id) for the RF medium."""
        return encode(
            "RADIO_POSITION", self.cfg.system_id, now_s,
            x_m=clamp("RADIO_POSITION", "x_m", round(z.real, 2)),
            y_m=clamp("RADIO_POSITION", "y_m", round(z.imag, 2)),
            z_m=clamp("RADIO_POSITION", "z_m", round(alt_m, 1)),
        )  # fmt: skip
