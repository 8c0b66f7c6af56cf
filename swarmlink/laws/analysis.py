"""docs/theory.md §11–14: the thesis' bounds for choosing weights and a release altitude, and where they fail.

Pure functions of the parameters. The time-of-convergence bound is given twice: as the thesis
writes it (Lemma 4.3.4 with the fast root λ1) and corrected (the slow root). The thesis pairs the
slow mode's coefficient c1 with the fast root; since ε(t) = c1·e^{λ_slow t} + c2·e^{λ_fast t} with
c2 < 0, the envelope that really bounds ε is c1·e^{λ_slow t}, and the thesis' time is too short
whenever the roots differ — :func:`lemma_4_3_4_check` shows the case on the lemma's own ODE.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from swarmlink.errors import ParameterError
from swarmlink.laws import forces
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area, FormationParams

G_M_S2 = 9.81  # gravitational acceleration, m/s² (the thesis' 2 g = 19 m/s² rounds this)


def _pos(name: str, value: float) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name}={value!r}: expected a finite number > 0")
    return float(value)


# --- damping and cohesion (Remark 3.2.1 / 4.3.2, Prop 3.2.3 / 4.3.3, Def 4.3.1) ---------------------
def damping_bound(m: float, k_a: float, length: float) -> float:
    """Smallest k_f for damped (non-oscillating) swarm motion: 2√(m k_a l(γ)) (Remark 3.2.1)."""
    return 2.0 * math.sqrt(_pos("m", m) * _pos("k_a", k_a) * _pos("length", length))


def thesis_damping(m: float, k_A1: float, length: float) -> float:
    """k_F = 2√(m k_A1 l(γ)) + 1, the choice of every chapter-4 run (§4.5)."""
    return damping_bound(m, k_A1, length) + 1.0


def cohesion_limit(delta: float, length: float, n_units: int) -> float:
    """Upper limit on k_M/k_A1 for a cohesive X swarm: δ³ l(γ)/(N − 1) (Prop 3.2.3 / 4.3.3)."""
    if n_units < 2:
        raise ParameterError(f"n_units={n_units!r}: cohesion needs at least 2 units")
    return _pos("delta", delta) ** 3 * _pos("length", length) / (n_units - 1)


def x_swarm_ratio(n_units: int) -> float:
    """Smallest Δ/δ of an X swarm: (N/(N−1))^{1/3} − 1 (Remark 4.3.3)."""
    if n_units < 2:
        raise ParameterError(f"n_units={n_units!r}: an X swarm needs at least 2 units")
    return (n_units / (n_units - 1)) ** (1.0 / 3.0) - 1.0


def is_x_swarm(z: npt.ArrayLike, delta: float, Delta: float) -> bool:
    """Definition 4.3.1: every d_ij ≥ δ + Δ, and (1 + Δ/δ)³ > |z_i − z_cm^i|/|z_i − z_cm| = N/(N−1)."""
    zz = np.asarray(z, dtype=np.complex128).ravel()
    n = zz.size
    if n < 2:
        raise ParameterError("is_x_swarm: need at least 2 positions")
    d = np.abs(zz[:, None] - zz[None, :])
    np.fill_diagonal(d, np.inf)
    return bool(d.min() >= delta + Delta and Delta / _pos("delta", delta) > x_swarm_ratio(n))


# --- time of convergence (Lemma 4.3.4, Remark 4.3.7) ---------------------------------------------
@dataclass(frozen=True)
class OverdampedMode:
    """a1 φ̈ + a2 φ̇ + a3 φ = 0 from φ(0) = φ0 at rest: φ = c1 e^{λ_slow t} + c2 e^{λ_fast t}."""

    a1: float
    a2: float
    a3: float
    phi0: float

    def __post_init__(self) -> None:
        if self.a2**2 <= 4 * self.a1 * self.a3:
            raise ParameterError(
                f"not overdamped: a2={self.a2:.4g} ≤ 2√(a1·a3) = {2 * math.sqrt(self.a1 * self.a3):.4g}"
                " (raise k_F, Remark 4.3.2)"
            )
        if self.a3 <= 0:
            raise ParameterError(
                f"a3={self.a3:.4g} ≤ 0: no restoring force (k_M too large, Prop 4.3.3)"
            )

    @property
    def root(self) -> float:
        return math.sqrt(self.a2**2 - 4 * self.a1 * self.a3)

    @property
    def lambda_fast(self) -> float:
        """λ1 of Remark 4.3.7, (−a2 − √(a2² − 4a1a3))/2a1: the more negative root."""
        return (-self.a2 - self.root) / (2 * self.a1)

    @property
    def lambda_slow(self) -> float:
        return (-self.a2 + self.root) / (2 * self.a1)

    @property
    def c1(self) -> float:
        """(φ0/2)(1 + a2/√(a2² − 4a1a3)) (Remark 4.3.7): the coefficient of the slow mode."""
        return 0.5 * self.phi0 * (1 + self.a2 / self.root)

    def phi(self, t: npt.ArrayLike) -> np.ndarray:
        t = np.asarray(t, float)
        c2 = self.phi0 - self.c1
        return self.c1 * np.exp(self.lambda_slow * t) + c2 * np.exp(self.lambda_fast * t)

    def time_to(self, phi_d: float, *, corrected: bool) -> float:
        """Bound on the time to reach φ_d: thesis (4.3.13) pairs c1 with λ_fast; corrected uses λ_slow."""
        lam = self.lambda_slow if corrected else self.lambda_fast
        return max(0.0, math.log(_pos("phi_d", phi_d) / self.c1) / lam)

    def exact_time_to(self, phi_d: float) -> float:
        """First t with φ(t) ≤ φ_d, by bisection on the exact solution (φ decreases monotonically)."""
        if self.phi0 <= phi_d:
            return 0.0
        hi = self.time_to(phi_d, corrected=True) + 1.0
        lo = 0.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self.phi(mid) > phi_d:
                lo = mid
            else:
                hi = mid
        return hi


@dataclass(frozen=True)
class ConvergenceBound:
    """t_m = t(ε_d) + t(r_c) (4.3.21–4.3.23), the thesis' and the corrected version."""

    centre: OverdampedMode  # ε = z_cm − z_c, a3 = k_A1 l(γ)
    spread: OverdampedMode  # υ_i = z_i − z_cm of the farthest unit, a4 = k_A1 l(γ) − k_M(N−1)/δ³
    eps_d_m: float
    r_c_m: float

    @property
    def thesis_s(self) -> float:
        return self.centre.time_to(self.eps_d_m, corrected=False) + self.spread.time_to(
            self.r_c_m, corrected=False
        )

    @property
    def corrected_s(self) -> float:
        return self.centre.time_to(self.eps_d_m, corrected=True) + self.spread.time_to(
            self.r_c_m, corrected=True
        )


def convergence_time(
    *,
    m: float,
    k_F: float,
    k_A1: float,
    length: float,
    k_M: float,
    n_units: int,
    delta: float,
    eps0_m: float,
    upsilon0_m: float,
    r_c_m: float,
    eps_d_m: float = 1.0,
) -> ConvergenceBound:
    """Lemma 4.3.4 applied to 4.3.17 and 4.3.19 with a1 = m, a2 = k_F, a3 = k_A1 l(γ),
    a4 = k_A1 l(γ) − k_M(N − 1)/δ³ (Remark 4.3.7).

    ``eps0_m`` = |z_cm(0) − z_c|, ``upsilon0_m`` = the largest |z_i(0) − z_cm(0)|; ``eps_d_m`` is the
    thesis' "infinitesimally small" radius for z_cm reaching z_c (it leaves the value open).
    """
    a3 = _pos("k_A1", k_A1) * _pos("length", length)
    if n_units < 2:
        raise ParameterError(f"n_units={n_units!r}: need at least 2 units")
    a4 = a3 - k_M * (n_units - 1) / _pos("delta", delta) ** 3
    centre = OverdampedMode(_pos("m", m), _pos("k_F", k_F), a3, max(eps0_m, eps_d_m))
    spread = OverdampedMode(m, k_F, a4, max(upsilon0_m, r_c_m))
    return ConvergenceBound(centre, spread, eps_d_m, _pos("r_c_m", r_c_m))


def convergence_from_release(
    z0: npt.ArrayLike, area: Area, eps_d_m: float = 1.0, margin: float = 1.01
) -> ConvergenceBound:
    """:func:`convergence_time` for units released at ``z0`` towards ``area``: δ from the X swarm at
    release (δ + Δ = the smallest starting spacing, Δ/δ ``margin`` × its minimum, Def 4.3.1),
    ε(0) = |z_cm − centre|, υ(0) = the largest |z_i − z_cm|, r_c the area's stage-1 circle."""
    zz = np.asarray(z0, dtype=np.complex128).ravel()
    if zz.size < 2:
        raise ParameterError("convergence_from_release: need at least 2 units")
    centre, r = area.circle
    d = np.abs(zz[:, None] - zz[None, :])
    np.fill_diagonal(d, np.inf)
    delta = float(d.min()) / (1 + margin * x_swarm_ratio(zz.size))
    zcm = zz.mean()
    p = area.params
    return convergence_time(
        m=p.m, k_F=p.k_F, k_A1=p.k_A1, length=area.contour.length, k_M=p.k_M, n_units=zz.size,
        delta=delta, eps0_m=abs(zcm - centre), upsilon0_m=float(np.max(np.abs(zz - zcm))), r_c_m=r,
        eps_d_m=eps_d_m,
    )  # fmt: skip


def lemma_4_3_4_check(mode: OverdampedMode, phi_d: float) -> dict[str, float]:
    """The lemma's claim t_d < ln(φ_d/c1)/λ1 against the exact solution: the thesis' bound, the
    exact time and the corrected bound (thesis ≤ exact ≤ corrected shows it is not conservative)."""
    return {
        "thesis_s": mode.time_to(phi_d, corrected=False),
        "exact_s": mode.exact_time_to(phi_d),
        "corrected_s": mode.time_to(phi_d, corrected=True),
    }


# --- vertical motion and release altitude (4.2.17, Prop 4.3.5) ------------------------------------
def _logcosh(x: float) -> float:
    x = abs(x)
    return x + math.log1p(math.exp(-2 * x)) - math.log(2.0)


def _drag_scale(m: float, rho: float, A_r: float, C_d: float) -> tuple[float, float]:
    """(k = ρ A_r C_d, the rate √(g k / 2m)) of the drag fall (4.3.32–4.3.33), every input checked."""
    k = _pos("rho", rho) * _pos("A_r", A_r) * _pos("C_d", C_d)
    return k, math.sqrt(G_M_S2 * k / (2 * _pos("m", m)))


def free_fall_distance(t_s: float, m: float, rho: float, A_r: float, C_d: float) -> float:
    """d(t) = (2m/(ρ A_r C_d)) ln cosh(t √(g ρ A_r C_d / 2m)) (4.3.33): fall from rest with drag."""
    k, rate = _drag_scale(m, rho, A_r, C_d)
    return 2 * m / k * _logcosh(t_s * rate)


def free_fall_speed(t_s: float, m: float, rho: float, A_r: float, C_d: float) -> float:
    """V(t) = √(2mg/(ρ A_r C_d)) tanh(t √(g ρ A_r C_d / 2m)) (4.3.32)."""
    k, rate = _drag_scale(m, rho, A_r, C_d)
    return math.sqrt(2 * m * G_M_S2 / k) * math.tanh(t_s * rate)


def free_fall_time(h_m: float, m: float, rho: float, A_r: float, C_d: float) -> float:
    """Inverse of :func:`free_fall_distance`: time to fall h from rest."""
    k, rate = _drag_scale(m, rho, A_r, C_d)
    y = max(0.0, h_m) * k / (2 * m)
    acosh_exp = y + math.log1p(math.sqrt(-math.expm1(-2 * y))) if y > 0 else 0.0
    return acosh_exp / rate


def release_altitude(t_m_s: float, m: float, rho: float, A_r: float, C_d: float) -> float:
    """Minimum release altitude above the area for a free-falling unit (Prop 4.3.5)."""
    return free_fall_distance(t_m_s, m, rho, A_r, C_d)


def release_altitude_glider(t_m_s: float, sink_rate_m_s: float) -> float:
    """The glider form of Prop 4.3.5: a glider trimmed at its sink rate w descends w·t_m, not the
    free-fall distance, so h_rel > w · t_m."""
    return _pos("sink_rate_m_s", sink_rate_m_s) * max(0.0, t_m_s)


# --- parameter suggestion (Remark 4.3.5) ----------------------------------------------------------
#: Fraction of the stage-1 circle's radius the stage-1 cluster may fill (suggest_params' k_M cap).
STAGE1_FILL = 0.7
#: suggest_params(grow_circle=True) grows a stage-1 circle whose cap would cut k_M below this share
#: of the spreading k_M (docs/theory.md §14)
CIRCLE_GROW_BELOW = 0.5
OBSTACLE_MARGIN = 2.0  # k_O: twice the force that balances the pushes toward an obstacle


def stage1_cluster_radius(n_units: int, k_M: float, k_A1: float, length: float) -> float:
    """Radius of the disc N units settle into under F_A1 + F_M: ≈ (N k_M/(k_A1 l(γ)))^{1/3}.

    Our estimate, not the thesis': force balance of a 1/r² repulsion in a linear trap. Stage 1 can
    only end (all inside r_c) if this is below r_c.
    """
    return (n_units * k_M / (_pos("k_A1", k_A1) * _pos("length", length))) ** (1.0 / 3.0)


@dataclass(frozen=True)
class Suggestion:
    params: FormationParams
    r_c_m: float
    d_m_m: float  # spacing of N units hex-packed in the stage-1 circle
    delta_m: float
    Delta_m: float
    cohesion_limit: float  # Prop 4.3.3: k_M/k_A1 below this keeps the X swarm cohesive
    hex_spacing_m: float  # spacing of N units hex-packed in the whole area
    circle: tuple[complex, float]  # the stage-1 circle these weights are for

    @property
    def cohesive(self) -> bool:
        return self.params.k_M / self.params.k_A1 < self.cohesion_limit


def hex_spacing(area_m2: float, n_units: int) -> float:
    """Spacing of N points on a hexagonal lattice covering the area: √(2A/(√3 N))."""
    if n_units < 1:
        raise ParameterError(f"n_units={n_units!r}: expected at least 1")
    return math.sqrt(2 * _pos("area_m2", area_m2) / (math.sqrt(3) * n_units))


def obstacle_weight(contour: Contour, obstacles: Sequence[Contour], k_R2: float, k_M: float,
                    a: float, standoff_m: float) -> float:
    """k_O of (4.4.6) that holds a unit ``standoff_m`` outside every obstacle's edge (our choice;
    the thesis gives no rule). There the obstacle's 1/r³ field must outweigh what pushes a unit
    toward it: the area's contour repulsion F_R2 (3.1.9), at most, and one neighbour at the hex
    spacing ``a`` under k_M/a². ``OBSTACLE_MARGIN`` times the balance; the field falls as the cube
    of the distance, so a few standoffs out it no longer empties the obstacle's surroundings.
    The ring of test points is each boundary sample moved ``standoff_m`` away from the obstacle's
    centroid: exact for a star-shaped obstacle, close for others."""
    need = 0.0
    for o in obstacles:
        out = o.z - o.centroid
        ring = o.z + standoff_m * out / np.abs(out)
        ring = ring[contour.winding_number(ring).astype(bool)]  # where a unit can be
        if ring.size == 0:
            continue
        push = np.abs(forces.contour_repulsion(ring, contour, k_R2, inside=np.ones(ring.size)))
        hold = np.abs(forces.contour_kernel(ring, o, 4))
        need = max(need, float(np.max((push + k_M / a**2) / hold)))
    return OBSTACLE_MARGIN * need


def suggest_params(
    contour: Contour,
    n_units: int,
    *,
    m: float = 100.0,
    omega_rad_s: float = 0.3,
    d_0: float = 0.0,
    steered: Contour | None = None,
    grow_circle: bool = False,
    obstacles: Sequence[Contour] = (),
) -> Suggestion:
    """Weights by Remark 4.3.5 where it decides, scaled from §4.5.1 where it does not.

    Remark 4.3.5: 1–2. N and the stage-1 circle radius r_c; 3. d_m for N units hex-packed in that
    circle, δ + Δ = d_m with Δ/δ 1 % above the X-swarm minimum; 4. the cohesion limit on k_M/k_A1
    (Prop 4.3.3), reported as ``cohesion_limit``. The thesis leaves the scale free; ours:
    k_A1 l(γ) = m ω² (§4.5.1 has ω ≈ 0.32 rad/s), k_F by §4.5, k_A2 = 4 k_A1 (the §4.5.1 ratio),
    k_M = 0.1 m ω² a³ and k_R2 = k_M/a with a the area's hex spacing, which reproduce §4.5.1's
    k_M = 6e6 at its a = 184 m and spread the units in the time a descent from a few km allows.
    k_M is capped so that stage 1 can end: N units under k_M in the trap k_A1 l(γ) gather in a disc
    of radius ≈ (N k_M/(k_A1 l))^{1/3} (448 m against 465 m measured in the §4.5.2 shape-2 run),
    which must fit in
    ``STAGE1_FILL`` × r_c. The thesis' own cohesion limit (``cohesive``) is stricter; §4.5.1's
    weights exceed it too, and still switch. With ``obstacles``, k_O by :func:`obstacle_weight`
    at a standoff of d_0 (1 m if d_0 is 0); without, 0.

    ``steered``: the contour the reference points are steered into (the guarded area; default
    ``contour``); its stage-1 circle is the one the switch is judged on. With ``grow_circle``, a
    circle too small for a k_M that spreads the swarm (a C shape, a thin strip: the cap would cut
    k_M below ``CIRCLE_GROW_BELOW`` of the spreading value) grows about its centre until the
    cluster of the spreading k_M fits; units outside the area at the switch are pulled in by
    stage 2 (docs/theory.md §14). The chapter-4 reproductions keep the thesis' circle.
    """
    if n_units < 2:
        raise ParameterError(f"n_units={n_units!r}: suggest_params needs at least 2 units")
    steered = contour if steered is None else steered
    centre, r_c = steered.stage1_circle
    length = contour.length
    stiffness = _pos("m", m) * _pos("omega_rad_s", omega_rad_s) ** 2  # k_A1 l(γ), N/m
    k_A1 = stiffness / length
    a = hex_spacing(contour.area, n_units)
    spreading = 0.1 * stiffness * a**3
    if grow_circle and STAGE1_FILL**3 * stiffness * r_c**3 / n_units < CIRCLE_GROW_BELOW * spreading:
        r_c = stage1_cluster_radius(n_units, spreading, k_A1, length) / STAGE1_FILL
    k_M = min(spreading, STAGE1_FILL**3 * stiffness * r_c**3 / n_units)
    d_m = hex_spacing(math.pi * r_c**2, n_units)  # N units hex-packed in the stage-1 circle
    ratio = 1.01 * x_swarm_ratio(n_units)
    delta = d_m / (1 + ratio)
    k_O = obstacle_weight(contour, obstacles, k_M / a, k_M, a, d_0 or 1.0) if obstacles else 0.0
    params = FormationParams(
        k_A1=k_A1,
        k_A2=4 * k_A1,
        k_R2=k_M / a,
        k_M=k_M,
        k_F=thesis_damping(m, k_A1, length),
        k_O=k_O,
        m=m,
        d_0=d_0,
    )
    return Suggestion(
        params, r_c, d_m, delta, d_m - delta, cohesion_limit(delta, length, n_units), a,
        (centre, r_c),
    )
