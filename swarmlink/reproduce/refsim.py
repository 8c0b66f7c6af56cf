"""The thesis' point-mass world (chapters 3–4), vectorised over units and seeded.

Horizontal: each unit is a point mass under the formation controller, ``m z̈ = u (+ drag)``,
integrated by :func:`swarmlink.laws.formation.integrate` (semi-implicit Euler) at a fixed ``dt_s``.
Vertical: free fall with drag from rest at the release altitude (4.2.17, exact solution 4.3.33), or a
glider's constant sink rate, or none (the planar chapter-3 world, run for ``t_max_s``).

Realistic terms (§4.4.2, §4.5): GPS noise σ on the positions the controllers use (velocities are
taken as measured exactly, as from an INS), the actuator limit and range limit of
:class:`~swarmlink.laws.formation.FormationParams`, horizontal drag (4.4.4), and packet loss on the
all-to-all position broadcast (each link drops independently; peers are then known by their last
heard position until ``peer_age_limit_s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarmlink.errors import ParameterError
from swarmlink.laws import analysis, forces
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import (
    Area,
    Formation,
    FormationParams,
    Stage,
    check_step,
    integrate,
)


@dataclass
class PeerTable:
    """What each unit last heard of each other unit: position and time heard (stages travel
    separately: the simulated units read each other's true stage).

    The reference simulator's view of the swarm through a lossy network (docs/theory.md §16);
    :meth:`view` turns it into the ``known``/``known_mask`` the controller takes. Agents keep
    their own peers from MAVLink (:mod:`swarmlink.parts.agent.controller`).
    """

    n_units: int
    age_limit_s: float
    z: np.ndarray = field(init=False)
    heard_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if self.n_units < 1:
            raise ParameterError(f"PeerTable.n_units={self.n_units!r}: expected ≥ 1")
        if not self.age_limit_s > 0:
            raise ParameterError(f"PeerTable.age_limit_s={self.age_limit_s!r}: expected > 0 s")
        self.z = np.zeros((self.n_units, self.n_units), np.complex128)
        self.heard_s = np.full((self.n_units, self.n_units), -np.inf)

    def grow(self, n_units: int) -> None:
        extra = n_units - self.n_units
        if extra <= 0:
            return
        self.z = np.pad(self.z, ((0, extra), (0, extra)))
        self.heard_s = np.pad(self.heard_s, ((0, extra), (0, extra)), constant_values=-np.inf)
        self.n_units = n_units

    def hear(self, delivered: np.ndarray, z_sent: np.ndarray, now_s: float) -> None:
        """``delivered[i, j]``: unit i received unit j's position ``z_sent[j]`` at ``now_s``."""
        d = np.asarray(delivered, bool)
        self.z = np.where(d, np.asarray(z_sent)[None, :], self.z)
        self.heard_s = np.where(d, now_s, self.heard_s)

    def view(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        mask = (now_s - self.heard_s) <= self.age_limit_s
        np.fill_diagonal(mask, False)
        return self.z, mask


@dataclass(frozen=True)
class FreeFall:
    """Vertical free fall with drag (4.2.17): the thesis' weapons."""

    m: float = 100.0  # kg (§4.5)
    rho: float = 1.814  # air density, kg/m³ (§4.5)
    A_r: float = 1.57  # vertical reference area, m² (§4.5)
    C_d: float = 0.4  # vertical drag coefficient (§4.5)

    def fallen_m(self, t_s: float) -> float:
        return analysis.free_fall_distance(t_s, self.m, self.rho, self.A_r, self.C_d)


@dataclass(frozen=True)
class Glide:
    """A glider descending at a constant sink rate."""

    sink_rate_m_s: float

    def fallen_m(self, t_s: float) -> float:
        return self.sink_rate_m_s * t_s


@dataclass(frozen=True)
class Realism:
    gps_sigma_m: float = 0.0  # σ of the position error η_i (4.4.7); realistic runs: 5 m
    rho: float = 1.814  # air density for horizontal drag, kg/m³
    A_rh: float = 0.0  # horizontal reference area, m²; realistic runs: 0.53
    C_dh: float = 0.0  # horizontal drag coefficient; realistic runs: 0.1
    packet_loss: float = 0.0  # probability each position broadcast is lost on each link
    peer_age_limit_s: float = 5.0  # a peer not heard for longer is dropped from F_M

    def __post_init__(self) -> None:
        for key in ("gps_sigma_m", "rho", "A_rh", "C_dh"):
            val = getattr(self, key)
            if not (math.isfinite(val) and val >= 0):
                raise ParameterError(f"Realism.{key}={val!r}: expected a finite number ≥ 0")
        if not 0 <= self.packet_loss < 1:
            raise ParameterError(f"Realism.packet_loss={self.packet_loss!r}: expected in [0, 1)")
        if not self.peer_age_limit_s > 0:
            raise ParameterError(
                f"Realism.peer_age_limit_s={self.peer_age_limit_s!r}: expected > 0"
            )


@dataclass(frozen=True)
class ShapeChange:
    t_s: float
    area: int
    contour: Contour
    params: FormationParams | None = None


@dataclass(frozen=True)
class AddUnits:
    t_s: float
    area: int
    z0: tuple[complex, ...]
    alt_m: float | None = None  # default: the mean altitude of the units flying


@dataclass(frozen=True)
class RemoveUnits:
    t_s: float
    ids: tuple[int, ...]


Event = ShapeChange | AddUnits | RemoveUnits


@dataclass(frozen=True)
class RefSimConfig:
    areas: tuple[Area, ...]
    z0: np.ndarray  # complex (N,), initial horizontal positions, m
    assignment: np.ndarray  # (N,) area index per unit
    dt_s: float = 0.05
    t_max_s: float = 600.0
    release_alt_m: float | np.ndarray | None = None  # None: planar world
    vertical: FreeFall | Glide | None = None
    realism: Realism = field(default_factory=Realism)
    events: tuple[Event, ...] = ()
    obstacles: tuple[Contour, ...] = ()
    freeze_alt_m: float | None = None
    record_every: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        z0 = np.asarray(self.z0, dtype=np.complex128).ravel()
        if z0.size == 0:
            raise ParameterError("RefSimConfig.z0: N = 0 units; need at least one")
        bad = np.flatnonzero(~np.isfinite(z0))
        if bad.size:
            raise ParameterError(f"RefSimConfig.z0[{int(bad[0])}] is not finite")
        if np.asarray(self.assignment).shape != z0.shape:
            raise ParameterError(
                f"RefSimConfig.assignment: expected {z0.size} area indices, got "
                f"{np.asarray(self.assignment).shape}"
            )
        if not (math.isfinite(self.t_max_s) and self.t_max_s > 0):
            raise ParameterError(f"RefSimConfig.t_max_s={self.t_max_s!r}: expected > 0 s")
        if self.record_every < 1:
            raise ParameterError(f"RefSimConfig.record_every={self.record_every!r}: expected ≥ 1")
        for a in self.areas:
            check_step(a.params, self.dt_s)
        if (self.release_alt_m is None) != (self.vertical is None):
            raise ParameterError("RefSimConfig: give both release_alt_m and vertical, or neither")
        if self.release_alt_m is not None:
            alt = np.broadcast_to(np.asarray(self.release_alt_m, float), z0.shape)
            if not np.all(np.isfinite(alt) & (alt > 0)):
                raise ParameterError("RefSimConfig.release_alt_m: expected altitudes > 0 m")
        object.__setattr__(self, "z0", z0)


@dataclass(frozen=True)
class StageSwitch:
    area: int
    t_s: float
    alt_m: float  # mean altitude of the area's flying units at the switch (NaN when planar)
    travel_m: float  # vertical distance travelled since release (NaN when planar)
    z: np.ndarray  # positions at the switch (the thesis' red dots)


@dataclass(frozen=True)
class Touchdown:
    unit: int
    t_s: float
    z: complex


@dataclass
class RefSimResult:
    config: RefSimConfig
    t_s: np.ndarray  # (T,)
    z: np.ndarray  # (T, N) complex; NaN where a unit is not (yet / any more) flying
    v: np.ndarray  # (T, N) complex
    u: np.ndarray  # (T, N) complex, the control input
    alt_m: np.ndarray  # (T, N); NaN when planar
    stage: np.ndarray  # (T, N) int8
    switches: list[StageSwitch]
    touchdowns: list[Touchdown]
    assignment: np.ndarray  # final area index per unit (−1 once removed by an event or landed)
    area_of: np.ndarray  # the area each unit was flying to, kept after it landed
    removed: list[int]  # units lost by a RemoveUnits event

    @property
    def final_z(self) -> np.ndarray:
        """Deployed position per unit: touchdown point, else the last position flown (NaN if lost)."""
        out = np.full(self.z.shape[1], np.nan + 0j)
        for k in range(self.z.shape[1]):
            col = self.z[:, k]
            ok = np.flatnonzero(~np.isnan(col))
            if ok.size:
                out[k] = col[ok[-1]]
        for td in self.touchdowns:
            out[td.unit] = td.z
        out[self.removed] = np.nan
        return out

    @property
    def speed(self) -> np.ndarray:
        return np.abs(self.v)


def simulate(cfg: RefSimConfig) -> RefSimResult:
    """Run the scenario to touchdown of every unit (or to ``t_max_s`` when planar)."""
    world = _World(cfg)
    pending = sorted(cfg.events, key=lambda e: e.t_s)
    for step in range(math.ceil(cfg.t_max_s / cfg.dt_s - 1e-9)):
        t = step * cfg.dt_s
        while pending and pending[0].t_s <= t + 1e-12:
            world.apply(pending.pop(0), t)
        if not world.form.active.any():
            break
        world.step(t)
        world.note_switches(t)
        if cfg.vertical is not None:
            world.fall(cfg.vertical, t + cfg.dt_s)
        if (step + 1) % cfg.record_every == 0 or not world.form.active.any():
            world.record(t + cfg.dt_s)
    return world.result()


class _World:
    """The point masses of one run: positions, velocities, altitudes, the controller, the record."""

    def __init__(self, cfg: RefSimConfig):
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        n0 = cfg.z0.size
        cap = n0 + sum(len(e.z0) for e in cfg.events if isinstance(e, AddUnits))
        self.z = np.full(cap, np.nan + 0j)
        self.z[:n0] = cfg.z0
        self.v = np.zeros(cap, np.complex128)
        self.u = np.zeros(cap, np.complex128)
        self.planar = cfg.vertical is None
        self.alt0 = np.full(cap, np.nan)
        self.t_rel = np.zeros(cap)  # release time per unit (added units release when they join)
        if not self.planar:
            self.alt0[:n0] = np.broadcast_to(np.asarray(cfg.release_alt_m, float), (n0,))
        self.alt = self.alt0.copy()
        self.form = Formation(
            list(cfg.areas), np.asarray(cfg.assignment, int), cfg.obstacles, cfg.freeze_alt_m
        )
        self.area_of = np.asarray(cfg.assignment, int).copy()
        self.mass = np.ones(cap)
        self.mass[:n0] = [cfg.areas[a].params.m for a in self.area_of]
        real = cfg.realism
        self.peers = PeerTable(n0, real.peer_age_limit_s) if real.packet_loss > 0 else None
        self.prev_stage = self.form.stage.copy()
        self.rec: dict[str, list] = {k: [] for k in ("t", "z", "v", "u", "alt", "stage")}
        self.switches: list[StageSwitch] = []
        self.touchdowns: list[Touchdown] = []
        self.removed: list[int] = []
        self.record(0.0)

    def record(self, t: float) -> None:
        n, cap = self.form.n_units, self.z.size
        flying = np.zeros(cap, bool)
        flying[:n] = self.form.active
        self.rec["t"].append(t)
        for key, arr in (("z", self.z), ("v", self.v), ("u", self.u), ("alt", self.alt)):
            self.rec[key].append(np.where(flying, arr, np.nan))
        st = np.zeros(cap, np.int8)
        st[:n] = self.form.stage
        self.rec["stage"].append(st)

    def apply(self, ev: Event, t: float) -> None:
        """A shape change, units removed or units added (§4.5.4, §4.5.5)."""
        form = self.form
        if isinstance(ev, ShapeChange):
            form.set_contour(ev.area, ev.contour, ev.params)
            return
        if isinstance(ev, RemoveUnits):
            form.remove_units(list(ev.ids))
            self.removed.extend(ev.ids)
            return
        n_before = form.n_units
        ids = form.add_units(ev.area, len(ev.z0))
        self.z[ids] = np.asarray(ev.z0, np.complex128)
        self.v[ids] = 0
        self.mass[ids] = self.cfg.areas[ev.area].params.m
        self.area_of = np.r_[self.area_of, np.full(len(ids), ev.area)]
        if not self.planar:
            flying_alt = self.alt[:n_before][form.active[:n_before]]
            a_new = ev.alt_m if ev.alt_m is not None else float(np.mean(flying_alt))
            self.alt0[ids], self.alt[ids], self.t_rel[ids] = a_new, a_new, t
        if self.peers is not None:
            self.peers.grow(form.n_units)
        self.prev_stage = np.r_[self.prev_stage, form.stage[ids]]

    def step(self, t: float) -> None:
        """Measure (GPS noise), hear the peers (packet loss), control, integrate with drag."""
        real, form, n = self.cfg.realism, self.form, self.form.n_units
        act = form.active
        zn, vn = self.z[:n], self.v[:n]
        meas = zn.copy()
        if real.gps_sigma_m > 0:
            noise = self.rng.normal(0.0, real.gps_sigma_m, (n, 2)) @ np.array([1.0, 1j])
            meas = np.where(act, zn + noise, zn)
        meas_safe = np.where(act, meas, 0)
        known = mask = None
        if self.peers is not None:
            delivered = (self.rng.random((n, n)) >= real.packet_loss) & act[None, :] & act[:, None]
            self.peers.hear(delivered, meas_safe, t)
            known, mask = self.peers.view(t)
        u = form.control(meas_safe, np.where(act, vn, 0), alt_m=np.where(act, self.alt[:n], np.inf),
                         known=known, known_mask=mask)
        phys = u.copy()
        if real.A_rh > 0 and real.C_dh > 0:
            phys += forces.horizontal_drag(np.where(act, vn, 0), real.rho, real.A_rh, real.C_dh)
        z_new, v_new = integrate(zn, vn, phys, self.mass[:n], self.cfg.dt_s)
        self.z[:n] = np.where(act, z_new, zn)
        self.v[:n] = np.where(act, v_new, vn)
        self.u[:n] = np.where(act, u, 0)

    def note_switches(self, t: float) -> None:
        """The first stage switch of each area: when, how high, how far the units had fallen."""
        form, alt, alt0 = self.form, self.alt, self.alt0
        for a in range(len(self.cfg.areas)):
            members = np.flatnonzero(form.assignment == a)
            was = self.prev_stage[members] == Stage.COHESIVE
            now = form.stage[members] != Stage.COHESIVE
            if members.size and was.any() and now.any() and not any(s.area == a for s in self.switches):
                mean_alt = float(np.mean(alt[members])) if not self.planar else math.nan
                travel = float(np.mean(alt0[members] - alt[members])) if not self.planar else math.nan
                self.switches.append(StageSwitch(a, t, mean_alt, travel, self.z[members].copy()))
        self.prev_stage = form.stage.copy()

    def fall(self, vertical: FreeFall | Glide, t_next: float) -> None:
        """One fall per distinct release time (units released together fall together); a unit at
        the ground has touched down and leaves the formation."""
        n, act = self.form.n_units, self.form.active
        t_rels, which = np.unique(self.t_rel[:n], return_inverse=True)
        fallen = np.array([vertical.fallen_m(max(0.0, t_next - tr)) for tr in t_rels])
        self.alt[:n] = self.alt0[:n] - fallen[which]
        landed = np.flatnonzero(act & (self.alt[:n] <= 0))
        for k in landed:
            self.touchdowns.append(Touchdown(int(k), t_next, complex(self.z[k])))
        if landed.size:
            self.alt[landed] = 0.0
            self.form.remove_units(landed)

    def result(self) -> RefSimResult:
        n, rec = self.form.n_units, self.rec
        return RefSimResult(
            config=self.cfg,
            t_s=np.asarray(rec["t"]),
            z=np.asarray(rec["z"])[:, :n],
            v=np.asarray(rec["v"])[:, :n],
            u=np.asarray(rec["u"])[:, :n],
            alt_m=np.asarray(rec["alt"])[:, :n],
            stage=np.asarray(rec["stage"])[:, :n],
            switches=self.switches,
            touchdowns=self.touchdowns,
            assignment=self.form.assignment.copy(),
            area_of=self.area_of,
            removed=self.removed,
        )
