"""The two-stage (+ freeze) formation controller of §4.2 as a small state machine over numpy arrays.

Every unit runs the same law (decentralised, homogeneous). Per area the controller is

* stage 1, cohesive: ``U_1 = F_A1 + F_M − F_F`` (4.2.9), attraction always on, towards the stage-1
  circle's centre, until every unit of the area is inside that circle;
* stage 2: ``U_2 = F̃_A2 + F_R2 + F_M − F_F`` (4.2.10, 4.4.5), the chapter-3 controller; it never
  switches back (Remark 4.2.1);
* freeze (§4.4.2, optional): once the first unit descends to ``freeze_alt_m`` the formation forces
  stop and only damping acts, so units that land early do not cause a redistribution.

Obstacle forces (4.4.6) add in every stage; the sum is saturated at ``F_max`` (4.4.2).

Knowledge of peers may be partial: ``known[i, j]`` is where unit i last heard unit j. The stage switch
is then decided per unit on what it knows, and the switch spreads with the messages: the rule is in
:meth:`Formation.update_stage`, with an optional fallback by time since release (``switch_by_s``,
off by default: the thesis has none).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from enum import IntEnum, StrEnum

import numpy as np
import numpy.typing as npt

from swarmlink.errors import ParameterError
from swarmlink.laws import forces
from swarmlink.laws.contour import Contour
from swarmlink.laws.forces import Positions


class Stage(IntEnum):
    """The controller's stage, numbered as the thesis counts them (they travel as these numbers)."""

    COHESIVE = 1  # stage 1: attraction to the stage-1 circle (§4.2)
    FORMATION = 2  # stage 2: the chapter-3 controller inside the area
    FROZEN = 3  # the optional freeze of §4.4.2: relative positions held for the landing


_COHESIVE, _FORMATION = int(Stage.COHESIVE), int(Stage.FORMATION)  # plain ints in the loops


class SwitchRule(StrEnum):
    """Which rule of :meth:`Formation.update_stage` moved a unit to stage 2 (docs/theory.md §9)."""

    EVIDENCE = "evidence"  # every unit it knows of inside the stage-1 circle, and a quorum known
    HEARD = "heard"  # a unit of its area it knows of had switched already
    FALLBACK = "fallback"  # still in stage 1 ``switch_by_s`` after its release (§9.1)


@dataclass(frozen=True)
class FormationParams:
    """Weights of one area's controller, in the thesis' names (§4.2, §4.4; SI units).

    For the chapter-3 single-stage controller set ``two_stage=False``; then k_A2, k_R2, k_M, k_F are
    the chapter's k_a, k_r, k_m, k_f.
    """

    k_A1: float  # stage-1 attraction weight (4.2.11), N/m²
    k_A2: float  # stage-2 attraction weight (4.2.12 / 4.4.5)
    k_R2: float  # contour repulsion weight (4.2.13)
    k_M: float  # inter-member repulsion weight (4.2.14 / 4.4.1)
    k_F: float  # damping, N·s/m (4.2.15); the thesis uses 2√(m k_A1 l(γ)) + 1
    m: float = 1.0  # mass of the unit (or of its reference point), kg
    k_AC: float = 0.0  # anti-chattering weight (4.4.5); 0 gives the plain F_A2
    k_O: float = 0.0  # obstacle weight (4.4.6)
    d_0: float = 0.0  # operational diameter, m (4.4.1); 0 gives the point law 3.1.10
    d_c: float = math.inf  # sensing / communication range for F_M, m (4.4.8)
    F_max: float = math.inf  # actuator limit, N (4.4.2); realistic runs: m · 2 g
    two_stage: bool = True

    def __post_init__(self) -> None:
        for key in ("k_A1", "k_A2", "k_R2", "k_M", "k_F", "k_AC", "k_O", "d_0"):
            val = getattr(self, key)
            if not isinstance(val, int | float) or not math.isfinite(val) or val < 0:
                raise ParameterError(f"FormationParams.{key}={val!r}: expected a finite number ≥ 0")
        if not (isinstance(self.m, int | float) and math.isfinite(self.m) and self.m > 0):
            raise ParameterError(f"FormationParams.m={self.m!r}: expected a mass > 0 kg")
        for key in ("d_c", "F_max"):
            val = getattr(self, key)
            if not isinstance(val, int | float) or math.isnan(val) or val <= 0:
                raise ParameterError(f"FormationParams.{key}={val!r}: expected > 0 (inf for none)")
        if self.d_0 >= self.d_c:
            raise ParameterError(f"FormationParams.d_0={self.d_0!r} must be below d_c={self.d_c!r}")

    def with_(self, **changes: object) -> FormationParams:
        return replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Area:
    """A deployment area: its contour, its controller and, optionally, a stage-1 circle by hand."""

    contour: Contour
    params: FormationParams
    stage1_circle: tuple[complex, float] | None = None  # default: Contour.stage1_circle

    @property
    def circle(self) -> tuple[complex, float]:
        return self.stage1_circle if self.stage1_circle is not None else self.contour.stage1_circle


@dataclass
class Formation:
    """Controller state for a swarm over one or more areas.

    ``assignment[i]`` is the area index of unit i, or -1 once the unit is lost or has landed; units
    are added with :meth:`add_units`. ``stage[i]`` is what unit i's controller runs.
    """

    areas: list[Area]
    assignment: np.ndarray
    obstacles: Sequence[Contour] = ()
    freeze_alt_m: float | None = None
    switch_quorum: float = 1.0  # fraction of an area's units a unit must know to decide the switch
    switch_by_s: float = math.inf  # still in stage 1 this long after release: switch (inf: never)
    stage: np.ndarray = field(init=False)
    frozen: bool = field(init=False, default=False)
    #: unit -> the rule that switched it to stage 2 (units that started there have none)
    switched_by: dict[int, SwitchRule] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        if not self.areas:
            raise ParameterError("Formation.areas: need at least one area")
        self.assignment = np.asarray(self.assignment, dtype=int).copy()
        if self.assignment.ndim != 1 or self.assignment.size == 0:
            raise ParameterError("Formation.assignment: need at least one unit (N = 0 given)")
        bad = (self.assignment < -1) | (self.assignment >= len(self.areas))
        if bad.any():
            raise ParameterError(
                f"Formation.assignment[{int(np.flatnonzero(bad)[0])}] is not an area index "
                f"(0..{len(self.areas) - 1}) or -1"
            )
        if not 0 < self.switch_quorum <= 1:
            raise ParameterError(f"switch_quorum={self.switch_quorum!r}: expected in (0, 1]")
        if not self.switch_by_s >= 0:
            raise ParameterError(f"switch_by_s={self.switch_by_s!r}: expected ≥ 0 s (inf: never)")
        self.stage = np.array([self._initial_stage(a) for a in self.assignment], dtype=np.int8)

    @classmethod
    def single(
        cls, contour: Contour, params: FormationParams, n_units: int, **kw: object
    ) -> Formation:
        if n_units < 1:
            raise ParameterError(f"n_units={n_units!r}: expected at least one unit")
        return cls([Area(contour, params)], np.zeros(int(n_units), int), **kw)  # type: ignore[arg-type]

    def _initial_stage(self, area: int) -> int:
        if area < 0:
            return Stage.FORMATION
        return Stage.COHESIVE if self.areas[area].params.two_stage else Stage.FORMATION

    @property
    def n_units(self) -> int:
        return int(self.assignment.size)

    @property
    def active(self) -> np.ndarray:
        return self.assignment >= 0

    # --- disturbances (§4.5.4, §4.5.5) -----------------------------------------------------------
    def set_contour(
        self, area: int, contour: Contour, params: FormationParams | None = None
    ) -> None:
        """Shape change in flight: units already in stage 2 stay there and re-distribute."""
        old = self.areas[area]
        self.areas[area] = Area(contour, params or old.params, None)

    def add_units(self, area: int, count: int) -> np.ndarray:
        """New units join ``area``; they enter the stage that area's units are already in."""
        if not 0 <= area < len(self.areas) or count < 1:
            raise ParameterError(f"add_units(area={area!r}, count={count!r}): bad area or count")
        members = self.assignment == area
        stage = int(self.stage[members].max()) if members.any() else self._initial_stage(area)
        ids = np.arange(self.n_units, self.n_units + count)
        self.assignment = np.r_[self.assignment, np.full(count, area)]
        self.stage = np.r_[self.stage, np.full(count, stage, dtype=np.int8)]
        return ids

    def remove_units(self, ids: npt.ArrayLike) -> None:
        """Units lost or landed leave the formation; the rest re-distribute."""
        self.assignment[np.asarray(ids, dtype=int)] = -1

    # --- the controller --------------------------------------------------------------------------
    def update_stage(
        self,
        z: np.ndarray,
        alt_m: np.ndarray | None = None,
        known: np.ndarray | None = None,
        known_mask: np.ndarray | None = None,
        rows: npt.ArrayLike | None = None,
        t_s: float | None = None,
    ) -> None:
        """Latch stage 1 → 2 and enter freeze; with ``rows``, decide only for those units (an agent
        decides for itself on what it knows).

        Rule (Remark 4.2.1 made decentralised): unit i of area a switches when every unit of a it
        knows of — itself included — is inside the stage-1 circle and it knows at least
        ``switch_quorum`` of the area's units; or when a unit it knows of has switched already (the
        stage travels with the position). What it knows is what the caller passes: an agent passes
        the peers it holds too, at their last known points. With full knowledge every unit of the
        area switches on the same step: the thesis' swarm-wide event. Fallback (docs/theory.md
        §9.1): at ``t_s`` (time since release) ≥ ``switch_by_s`` a unit switches on its own. Freeze
        is entered swarm-wide when any active unit is at or below ``freeze_alt_m``.
        """
        self._enter_freeze(alt_m)
        if known is not None and known_mask is None:
            known_mask = np.ones(known.shape, bool)
        new_stage = self.stage.copy()
        late = t_s is not None and t_s >= self.switch_by_s
        for a, area in enumerate(self.areas):
            members = self.assignment == a
            cand = np.flatnonzero(members & (self.stage == Stage.COHESIVE))
            if rows is not None:
                cand = np.intersect1d(cand, rows)
            if cand.size == 0:
                continue
            if known is None:  # full knowledge: one swarm-wide decision for the area
                centre, radius = area.circle
                if np.all(np.abs(z[members] - centre) <= radius):
                    self._switch(new_stage, cand, SwitchRule.EVIDENCE)
                elif late:
                    self._switch(new_stage, cand, SwitchRule.FALLBACK)
                continue
            area_of = self.assignment.tolist()
            for i in cand.tolist():
                pos = np.array(known[i], dtype=np.complex128)
                pos[i] = z[i]
                rule = self._decide(i, pos.tolist(), known_mask[i].tolist(), area_of, a,
                                    area.circle, late)
                if rule is not None:
                    self._switch(new_stage, [i], rule)
        self.stage = new_stage

    def unit_update_stage(self, i: int, view: Sequence[complex], alt_m: Sequence[float],
                          known: Sequence[bool], t_s: float | None = None) -> None:
        """:meth:`update_stage` for unit i alone on its own view: ``view`` (N) is where it
        believes every unit is (its own entry its own position), ``known`` (N) which of them it
        knows. What one agent decides each tick, without the N×N arrays of the swarm-wide call;
        lists of plain numbers, as an agent's row is a dozen of them, where numpy's cost per call
        was most of the time."""
        self._enter_freeze(alt_m)
        a = int(self.assignment[i])
        if a < 0 or self.stage[i] != _COHESIVE:  # a numpy scalar against an IntEnum: 6 µs
            return
        late = t_s is not None and t_s >= self.switch_by_s
        rule = self._decide(i, view, known, self.assignment.tolist(), a, self.areas[a].circle,
                            late)
        if rule is not None:
            self._switch(self.stage, [i], rule)

    def _enter_freeze(self, alt_m: npt.ArrayLike | Sequence[float] | None) -> None:
        """Freeze swarm-wide once any active unit is at or below ``freeze_alt_m`` (§4.4.2)."""
        if self.freeze_alt_m is not None and alt_m is not None and not self.frozen:
            low = self.freeze_alt_m
            heights = alt_m.tolist() if isinstance(alt_m, np.ndarray) else alt_m
            if any(h <= low for h, area in zip(heights, self.assignment.tolist(), strict=True)
                   if area >= 0):
                self.frozen = True
                self.stage[:] = Stage.FROZEN

    def _decide(self, i: int, pos: Sequence[complex], known: Sequence[bool],
                area_of: Sequence[int], a: int, circle: tuple[complex, float],
                late: bool) -> SwitchRule | None:
        """Whether unit i of area ``a``, in stage 1, switches, on where it believes the units
        are (``pos``, its own entry its own position) and which it knows (``area_of``: each
        unit's area): the rule of :meth:`update_stage`."""
        counted = [j for j, (k, area) in enumerate(zip(known, area_of, strict=True))
                   if (k and area == a) or j == i]
        stage = self.stage.tolist()
        if any(stage[j] >= _FORMATION for j in counted):
            return SwitchRule.HEARD
        centre, radius = circle
        quorum = len(counted) >= self.switch_quorum * area_of.count(a)
        if quorum and all(abs(pos[j] - centre) <= radius for j in counted):
            return SwitchRule.EVIDENCE
        return SwitchRule.FALLBACK if late else None

    def _switch(self, stage: np.ndarray, units: npt.ArrayLike, rule: SwitchRule) -> None:
        for i in np.asarray(units, dtype=int).ravel():
            stage[i] = Stage.FORMATION
            self.switched_by[int(i)] = rule

    def control(
        self,
        z: npt.ArrayLike,
        v: npt.ArrayLike,
        *,
        alt_m: npt.ArrayLike | None = None,
        known: np.ndarray | None = None,
        known_mask: np.ndarray | None = None,
        update: bool = True,
        rows: npt.ArrayLike | None = None,
        t_s: float | None = None,
    ) -> np.ndarray:
        """u_i for every unit (complex N), or only for ``rows``; zero for the others and for units
        that left. Updates the stage latch first (``t_s``: time since release, for the fallback).

        ``z``/``v`` are each unit's own measured position and velocity; ``known``/``known_mask``
        what each unit knows of the others (full knowledge if omitted).
        """
        z = forces._check_z(z)
        v = forces._check_z(v, "v")
        n = self.n_units
        if z.size != n or v.size != n:
            raise ParameterError(f"z and v: expected {n} units, got {z.size} and {v.size}")
        alt = None if alt_m is None else np.asarray(alt_m, float)
        sel = None if rows is None else np.asarray(rows, dtype=int).ravel()
        if update:
            self.update_stage(z, alt, known, known_mask, sel, t_s)
        u = np.zeros(n, dtype=np.complex128)
        act = self.active
        if not act.any():
            return u
        peer_mask = None
        if known is not None:
            peer_mask = (
                np.ones((n, n), bool) if known_mask is None else np.asarray(known_mask, bool)
            )
            peer_mask = peer_mask & act[None, :]
        for a, area in enumerate(self.areas):
            idx = np.flatnonzero(self.assignment == a)
            if sel is not None:
                idx = np.intersect1d(idx, sel)
            if idx.size == 0:
                continue
            p = area.params
            u[idx] = self._area_control(area, idx, z, v, act, known, peer_mask)
            u[idx] -= forces.damping(v[idx], p.k_F)
            for obs in self.obstacles:
                u[idx] += forces.obstacle(z[idx], obs, p.k_O)
            if math.isfinite(p.F_max):
                u[idx] = forces.saturate(u[idx], p.F_max)
        return u

    def _area_control(
        self,
        area: Area,
        idx: np.ndarray,
        z: np.ndarray,
        v: np.ndarray,
        act: np.ndarray,
        known: np.ndarray | None,
        peer_mask: np.ndarray | None,
    ) -> np.ndarray:
        p = area.params
        out = np.zeros(idx.size, dtype=np.complex128)
        if self.frozen:
            return out
        zi = z[idx]
        # F_M over every other active unit of any area, as unit i knows them
        if known is None:
            sub = np.flatnonzero(act)
            fm_all = forces.inter_member(z[sub], p.k_M, p.d_0, p.d_c)
            pos = np.searchsorted(sub, idx)
            out += fm_all[pos]
        else:
            out += forces.inter_member(z, p.k_M, p.d_0, p.d_c, known=known, known_mask=peer_mask)[
                idx
            ]
        return out + self._contour_forces(area, zi, self.stage[idx])

    @staticmethod
    def _contour_forces(area: Area, zi: np.ndarray, stage: np.ndarray) -> np.ndarray:
        """The area's pull and push on units at ``zi`` in ``stage``: F_A1 in stage 1 (4.2.11),
        F̃_A2 + F_R2 after (4.4.5, 4.2.13)."""
        s1 = stage == Stage.COHESIVE
        if s1.all():  # one stage for all (an agent's own row): no masks
            return Formation._stage1_pull(area, zi)
        if not s1.any():
            return Formation._stage2_forces(area, zi)
        out = np.zeros(zi.size, dtype=np.complex128)
        out[s1] = Formation._stage1_pull(area, zi[s1])
        out[~s1] = Formation._stage2_forces(area, zi[~s1])
        return out

    @staticmethod
    def _stage1_pull(area: Area, zi: Positions) -> Positions:
        """F_A1 toward the stage-1 circle's centre, always on (4.2.11), on an array or one point."""
        return forces.stage1_attraction(zi, area.contour, area.params.k_A1, area.circle[0])

    @staticmethod
    def _stage2_forces(area: Area, zi: np.ndarray) -> np.ndarray:
        """F̃_A2 + F_R2 (4.4.5, 4.2.13). Inside γ, F̃_A2 is zero (its factor 1 − n) and F_R2 is
        the contour kernel: where every point is inside (an agent's own row, most ticks of stage
        2) only the kernel is computed, the same value without the zero terms' array calls (a
        quarter of the stage-2 forces' time for one point)."""
        p, n = area.params, area.contour.winding_number(zi)
        if p.k_R2 > 0 and n.all():
            return p.k_R2 * forces.contour_kernel(zi, area.contour, 3)
        return (forces.anti_chattering_attraction(zi, area.contour, p.k_A2, p.k_AC, n)
                + forces.contour_repulsion(zi, area.contour, p.k_R2, n))

    def unit_control(self, i: int, view: Sequence[complex], v_i: complex,
                     heard: Sequence[bool]) -> complex:
        """u_i for unit i alone on its own view (4.2.9, 4.2.10): ``view`` (N) is where it believes
        every unit is (its own entry its own position), ``heard`` (N) which of them count for F_M.
        :meth:`control`'s row i with ``known[i] = view``, without its N×N arrays: what one agent
        evaluates each tick, in plain numbers but for the contour's K samples. The stage latch is
        :meth:`unit_update_stage`'s."""
        area_of = self.assignment.tolist()
        a = area_of[i]
        if a < 0:
            return 0j
        area = self.areas[a]
        p = area.params
        z_i = _finite(view, i)
        u = 0j
        if not self.frozen:
            peers = [j for j, (h, area_j) in enumerate(zip(heard, area_of, strict=True))
                     if h and area_j >= 0 and j != i]
            u += forces.unit_inter_member(z_i, i, [_finite(view, j) for j in peers], peers,
                                          p.k_M, p.d_0, p.d_c)
            if self.stage[i] == _COHESIVE:
                u += self._stage1_pull(area, z_i)
            else:
                u += complex(self._stage2_forces(area, np.array([z_i]))[0])
        u -= p.k_F * complex(v_i)
        for obs in self.obstacles:
            u += complex(forces.obstacle(np.array([z_i]), obs, p.k_O)[0])
        if abs(u) > p.F_max:
            u *= p.F_max / abs(u)
        return u


def _finite(view: Sequence[complex], j: int) -> complex:
    """Entry j of a unit's view, which must be finite (as :func:`forces._check_z` has it)."""
    z = complex(view[j])
    if not (math.isfinite(z.real) and math.isfinite(z.imag)):
        raise ParameterError(f"view[{j}] is not finite ({z}); positions must be finite")
    return z


def integrate(z: Positions, v: Positions, u: Positions, m: float | np.ndarray,
              dt_s: float) -> tuple[Positions, Positions]:
    """One step of m z̈ = u (3.1.2) by semi-implicit (symplectic) Euler: v += u/m·dt, then z += v·dt.

    First order, but it keeps the damped oscillator's energy decay right; stable while
    dt < 2m/k_F for the damping alone (check with :func:`check_step`).
    """
    v_new = v + (u / m) * dt_s
    return z + v_new * dt_s, v_new


def check_step(params: FormationParams, dt_s: float) -> None:
    """Reject a time step too coarse for the damping to stay stable (dt < m/k_F, half the limit)."""
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt_s={dt_s!r}: expected a time step > 0 s")
    if params.k_F > 0 and dt_s >= params.m / params.k_F:
        raise ParameterError(
            f"dt_s={dt_s!r} is too coarse for k_F={params.k_F!r}, m={params.m!r}: "
            f"need dt_s < m/k_F = {params.m / params.k_F:.4g} s"
        )
