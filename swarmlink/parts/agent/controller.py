"""One unit's formation controller on typed positions: no bytes, no clock of its own.

Fixed-wing reality (docs/theory.md §17): a glider cannot hover, so the thesis' point mass is the
unit's *reference point*. Each step the controller evaluates the formation law at its reference
point against the peers it knows, integrates ``m z̈ = u`` for the reference (semi-implicit Euler,
speed capped at ``ref_speed_max_m_s`` so the glider can follow), and says what to send the vehicle:

* ``position``: the reference point itself; the autopilot flies to it and circles it (any
  autopilot that takes GUIDED targets), ours lands on it (the vehicle's final glide);
* ``velocity``: the course to the reference point at the cruise airspeed; the glider overflies the
  point and turns back, circling it;
* ``attitude``: bank proportional to the course error to the reference point (±``BANK_MAX_DEG``)
  at a fixed glide pitch; the agent closes the guidance loop itself.

A peer counts with its reference point when its agent was heard within ``peer_age_limit_s``, else
with its vehicle's position (a vehicle without an agent still repels), and not at all once below
``LANDED_ALT_M``. A peer silent for longer is *held*: its last reference point (or position) counts
for the stage switch until ``peer_hold_s``, so a flickering link does not drop it from the quorum;
F_M keeps to the peers heard within ``peer_age_limit_s`` (a held point may be seconds stale).
When no peer at all has been heard for ``peer_age_limit_s`` the network is lost: the reference
holds where it is, inside its area, until peers are heard again (docs/theory.md §17). Own position
older than ``own_stale_s``: hold (the reference stops, the last setpoint is repeated); older than
``failsafe_s``: no more setpoints, so the autopilot falls back to its own failsafe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarmlink.adapters.contracts import SetpointKind, TickRecord
from swarmlink.adapters.mavlink.messages import (
    POSITION_AND_VELOCITY,
    VELOCITY_ONLY,
    AttitudeTarget,
    GlobalPosition,
    PositionTarget,
)
from swarmlink.laws.formation import Formation, Stage, SwitchRule, integrate
from swarmlink.parts.agent.config import MAX_CATCHUP, AgentConfig
from swarmlink.scenario import Output

GLIDE_PITCH_DEG = -4.0  # attitude mode: nominal glide pitch; the SITL clamps it for airspeed
BANK_MAX_DEG = 30.0  # attitude mode: commanded bank limit
BANK_PER_RAD = 40.0  # attitude mode: degrees of bank per radian of course error
LANDED_ALT_M = 0.5  # a peer this close to the ground has landed: not a formation member any more
#: a peer as the controller counts it: local position, height, heard within peer_age_limit_s
PeerPoint = tuple[complex, float, bool]


@dataclass
class Fix:
    """A position report: where, how high above the ground, how fast, and when it was received."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # above the origin ground
    v: complex  # ground velocity east + i·north, m/s
    t_rx_s: float  # agent clock at reception
    time_boot_ms: int

    @classmethod
    def of_position(cls, pos: GlobalPosition, now_s: float) -> Fix:
        return cls(pos.lat_deg, pos.lon_deg, pos.relative_alt_m,
                   complex(pos.v_east_m_s, pos.v_north_m_s), now_s, pos.time_boot_ms)

    @classmethod
    def of_reference(cls, target: PositionTarget, now_s: float) -> Fix:
        return cls(target.lat_deg, target.lon_deg, target.alt_m,
                   complex(target.v_east_m_s, target.v_north_m_s), now_s, target.time_boot_ms)


@dataclass(frozen=True)
class Decision:
    """What one controller step says: what to send the vehicle, and what it recorded."""

    kind: SetpointKind
    target: PositionTarget | AttitudeTarget | None  # None: hold or none
    stage_changed: bool
    own_z: complex
    record: TickRecord


class Controller:
    """Feed it positions (:meth:`own_position`, :meth:`peer_position`, ...); :meth:`step` at the
    controller rate once there is an own position."""

    def __init__(self, cfg: AgentConfig):
        self.n_units = len(cfg.assignment)
        self.use_config(cfg)
        self.own: Fix | None = None
        self.released_s: float | None = None  # the first own position: the unit's release
        self.peers: dict[int, Fix] = {}  # unit -> its vehicle's last GLOBAL_POSITION_INT heard
        self.peer_refs: dict[int, Fix] = {}  # unit -> its agent's last reference point heard
        self.peer_stage: dict[int, int] = {}
        self.heard_at: dict[int, float] = {}  # unit -> when anything of it was last heard
        self.z_ref: complex | None = None
        self.v_ref = 0j
        self.landed = False
        self._last_step_s: float | None = None  # when the reference last moved
        self._geodetic_last: tuple[complex, float, float] | None = None

    def use_config(self, cfg: AgentConfig) -> None:
        """Steer by ``cfg`` from now on: its areas, their stage-1 circles, its fallback switch.
        The stage latch starts again, so only before any unit has switched."""
        ctl = cfg.controller
        self.cfg = cfg
        self.form = Formation(
            list(cfg.areas), np.asarray(cfg.assignment), cfg.obstacles, ctl.freeze_alt_m,
            ctl.switch_quorum, cfg.switch_by_s,
        )  # fmt: skip

    @property
    def stage(self) -> int:
        return int(self.form.stage[self.cfg.unit])

    @property
    def switched_by(self) -> SwitchRule | None:
        """The rule that moved this unit to stage 2 (None: not switched, or never in stage 1)."""
        return self.form.switched_by.get(self.cfg.unit)

    def own_position(self, pos: GlobalPosition, now_s: float) -> None:
        self.own = Fix.of_position(pos, now_s)
        if self.released_s is None:
            self.released_s = now_s

    def peer_position(self, unit: int, pos: GlobalPosition, now_s: float) -> None:
        self.peers[unit] = Fix.of_position(pos, now_s)
        self.heard_at[unit] = now_s

    def peer_reference(self, unit: int, target: PositionTarget, now_s: float) -> None:
        self.peer_refs[unit] = Fix.of_reference(target, now_s)
        self.heard_at[unit] = now_s

    def peer_said_stage(self, unit: int, stage: int, now_s: float) -> None:
        self.peer_stage[unit] = max(stage, self.peer_stage.get(unit, Stage.COHESIVE))
        self.heard_at[unit] = now_s

    def visible(self, now_s: float) -> dict[int, Fix]:
        """Peers to reckon with now: each one's reference point if its agent was heard within
        ``peer_age_limit_s``, else its vehicle's position; a peer silent for longer is held, by
        its last reference point (its last position if it never sent one), until ``peer_hold_s``;
        never a landed one. A fix older than ``peer_hold_s`` can never count again, so it is
        forgotten: a unit that heard the whole swarm once walks only its neighbours each tick."""
        ctl = self.cfg.controller
        fresh, held = ctl.peer_age_limit_s, ctl.peer_hold_s
        refs, positions = self.peer_refs, self.peers
        out: dict[int, Fix] = {}
        for j in sorted(refs.keys() | positions.keys()):  # plain loops: N peers per tick
            ref, pos = refs.get(j), positions.get(j)
            if ref is not None and now_s - ref.t_rx_s > held:
                del refs[j]
                ref = None
            if pos is not None and now_s - pos.t_rx_s > held:
                del positions[j]
                pos = None
            if ref is not None and now_s - ref.t_rx_s <= fresh:
                chosen = ref
            elif pos is not None and now_s - pos.t_rx_s <= fresh:
                chosen = pos
            elif ref is not None:
                chosen = ref
            elif pos is not None:
                chosen = pos
            else:
                continue
            if chosen.alt_m > LANDED_ALT_M:
                out[j] = chosen
        return out

    def heard(self, now_s: float) -> int:
        """Peers heard (anything: position, reference, stage; landed or not) within
        ``peer_age_limit_s``: the network, where :meth:`visible` is the formation."""
        limit = self.cfg.controller.peer_age_limit_s
        return sum(1 for t in self.heard_at.values() if now_s - t <= limit)

    def network_lost(self, now_s: float, heard: int | None = None) -> bool:
        """No peer heard for ``peer_age_limit_s`` by a unit that had heard one (docs/theory.md
        §17): the swarm network is gone for it, not a peer. ``heard``: :meth:`heard` at
        ``now_s``, when the caller has it."""
        if heard is None:
            heard = self.heard(now_s)
        return self.n_units > 1 and bool(self.heard_at) and heard == 0

    def local(self, fixes: list[Fix]) -> list[complex]:
        """Local positions of several fixes (the laws' complex metres), each report converted once
        for every agent of the frame."""
        return self.cfg.frame.points_to_complex([f.lat_deg for f in fixes],
                                                [f.lon_deg for f in fixes])

    def step(self, now_s: float) -> Decision:
        """One controller tick at ``now_s``; needs an own position."""
        own = self.own
        assert own is not None, "step before the first own position"
        visible, heard = self.visible(now_s), self.heard(now_s)
        zs = self.local([own, *visible.values()])
        own_z = zs[0]
        if self.z_ref is None:
            self.z_ref = own_z  # the reference starts where the unit is released
        ctl = self.cfg.controller
        age = now_s - own.t_rx_s
        stage_before = self.stage
        target: PositionTarget | AttitudeTarget | None = None
        if self.landed or age > ctl.failsafe_s:
            kind = SetpointKind.NONE  # landed, or the autopilot's own failsafe takes over
        elif age > ctl.own_stale_s:
            kind = SetpointKind.HOLD
            self._last_step_s = None  # the reference stops; it does not catch up afterwards
        else:
            fresh = now_s - ctl.peer_age_limit_s
            peer_z = {j: (zj, f.alt_m, f.t_rx_s >= fresh)
                      for (j, f), zj in zip(visible.items(), zs[1:], strict=True)}
            dt = self.reference_dt(now_s)
            if not self.network_lost(now_s, heard):
                self._step_reference(peer_z, dt, now_s)
            elif self._inside_own_area(self.z_ref):
                self._hold_formation(peer_z, now_s)
            else:  # lost outside its area: alone, attraction brings it in; then it holds
                self._step_reference({}, dt, now_s)
            kind = SetpointKind(ctl.output)
            target = self._setpoint(own, own_z)
        record = TickRecord(now_s, own_z, own.alt_m, own.v, self.z_ref, self.v_ref, self.stage,
                            kind, len(visible), heard, str(self.switched_by or ""))
        return Decision(kind, target, self.stage != stage_before, own_z, record)

    def _inside_own_area(self, z: complex) -> bool:
        contour = self.cfg.areas[self.cfg.assignment[self.cfg.unit]].contour
        return bool(contour.winding_number([z])[0])

    def _hold_formation(self, peer_z: dict[int, PeerPoint], now_s: float) -> None:
        """The network is lost and the reference is inside its area: it stops where it is, so the
        formation built so far is what lands (docs/theory.md §17); alone, the law would pull it to
        the centre, onto every other unit doing the same. The stage latch still runs, on what the
        unit holds, so the fallback switch and the freeze come as they would."""
        self.v_ref = 0j
        z, alt, known, _ = self._arrays(peer_z)
        self._update_stage(z, alt, known, now_s)

    def _update_stage(self, z: list[complex], alt: list[float], known: list[bool],
                      now_s: float) -> None:
        """The stage latch for this unit on every peer it knows, held ones included (§9.1)."""
        self.form.unit_update_stage(self.cfg.unit, z, alt, known, self._since_release(now_s))

    def _since_release(self, now_s: float) -> float:
        return now_s - (now_s if self.released_s is None else self.released_s)

    def reference_dt(self, now_s: float) -> float:
        """The sim time this reference step covers: the controller period, or the time since the
        last step when the process ran late (up to ``MAX_CATCHUP`` periods), so a loaded machine
        slows the controller's wall rate, not its reference point's dynamics."""
        dt = self.cfg.dt_s
        last, self._last_step_s = self._last_step_s, now_s
        if last is None or abs(now_s - last - dt) < 1e-6:
            return dt
        return min(max(now_s - last, 0.0), MAX_CATCHUP * dt)  # no floor: lateness is not time

    def _arrays(
        self, peer_z: dict[int, PeerPoint]
    ) -> tuple[list[complex], list[float], list[bool], list[bool]]:
        """(z, alt, known, heard) of the swarm as this unit knows it, its own row its
        reference; ``known`` masks every peer counted, ``heard`` those heard within
        ``peer_age_limit_s``. The peers' stages as they said them, and a switch heard of latched
        (§9, rule 2: a unit of its area that it heard say stage ≥ 2 has switched, whether or not
        it still counts it). Lists: the laws take one unit's row in plain numbers."""
        n, i = self.n_units, self.cfg.unit
        assert self.own is not None and self.z_ref is not None
        z, alt = [0j] * n, [math.inf] * n
        known, heard = [False] * n, [False] * n
        for j, (zj, alt_j, fresh) in peer_z.items():
            z[j], alt[j], known[j], heard[j] = zj, alt_j, True, fresh
        z[i], alt[i] = self.z_ref, self.own.alt_m
        assignment, stage = self.cfg.assignment, self.form.stage
        mine, stages = assignment[i], stage.tolist()
        cohesive, formation = int(Stage.COHESIVE), int(Stage.FORMATION)  # plain ints in the loop
        for j, st in self.peer_stage.items():  # what the others said of their stage
            if stages[j] == cohesive:
                stage[j] = stages[j] = st
            if st >= formation and assignment[j] == mine and stages[i] == cohesive:
                stage[i] = stages[i] = formation
                self.form.switched_by[i] = SwitchRule.HEARD
        return z, alt, known, heard

    def _step_reference(self, peer_z: dict[int, PeerPoint], dt: float, now_s: float) -> None:
        """One step of m z̈ = u for the reference. The stage latch judges every peer it knows,
        held ones at their last points (§9.1); F_M only those heard within peer_age_limit_s: a
        held point may be seconds stale, and repelling from where a neighbour was put units of
        the 34-unit gallery run closer than d_0 on the ground (docs/theory.md §17)."""
        i = self.cfg.unit
        z, alt, known, heard = self._arrays(peer_z)
        assert self.z_ref is not None
        self._update_stage(z, alt, known, now_s)
        u = self.form.unit_control(i, z, self.v_ref, heard)
        m = self.cfg.areas[self.cfg.assignment[i]].params.m
        _, v_new = integrate(self.z_ref, self.v_ref, u, m, dt)
        cap = self.cfg.controller.ref_speed_max_m_s
        if abs(v_new) > cap:
            v_new *= cap / abs(v_new)
        self.v_ref = v_new
        self.z_ref = self.z_ref + v_new * dt  # integrate's position step, at the capped speed

    def _setpoint(self, own: Fix, own_z: complex) -> PositionTarget | AttitudeTarget:
        assert self.z_ref is not None
        to_ref = self.z_ref - own_z
        output = self.cfg.controller.output
        if output == Output.ATTITUDE:
            course_err = _wrap(np.angle(to_ref) - np.angle(own.v)) if abs(own.v) > 0.5 else 0.0
            # angles here are math angles (from east, counter-clockwise); a positive error means
            # the reference is to the left, which is a negative (left) bank in NED
            bank = -max(-BANK_MAX_DEG, min(BANK_MAX_DEG, BANK_PER_RAD * course_err))
            return AttitudeTarget.from_euler(
                math.radians(bank), math.radians(GLIDE_PITCH_DEG), own.time_boot_ms
            )
        lat, lon = self._geodetic(self.z_ref)
        if output == Output.POSITION:
            return PositionTarget(lat, lon, own.alt_m, time_boot_ms=own.time_boot_ms)
        if abs(to_ref) > 1e-6:
            direction = to_ref / abs(to_ref)
        else:
            direction = own.v / abs(own.v) if abs(own.v) > 0 else 1 + 0j
        vel = direction * self.cfg.airspeed_m_s  # east + i·north
        return PositionTarget(lat, lon, own.alt_m, vel.imag, vel.real, type_mask=VELOCITY_ONLY,
                              time_boot_ms=own.time_boot_ms)

    def reference_target(self) -> PositionTarget:
        """The reference point to tell the peers, ``alt_m`` = this unit's height above ground."""
        assert self.own is not None and self.z_ref is not None
        lat, lon = self._geodetic(self.z_ref)
        return PositionTarget(lat, lon, self.own.alt_m, self.v_ref.imag, self.v_ref.real,
                              type_mask=POSITION_AND_VELOCITY, time_boot_ms=self.own.time_boot_ms)

    def _geodetic(self, z: complex) -> tuple[float, float]:
        """(lat, lon) of a local point; the last one is kept, as the setpoint and the reference
        told the peers are the same point each tick."""
        if self._geodetic_last is None or self._geodetic_last[0] != z:
            lat, lon, _ = self.cfg.frame.point_to_geodetic(z.real, z.imag, 0.0)
            self._geodetic_last = (z, lat, lon)
        return self._geodetic_last[1], self._geodetic_last[2]


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)
