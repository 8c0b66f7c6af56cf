"""Chapter 4 runs (docs/theory.md §16): the two-stage controller, release altitude, realistic terms.
In-flight changes and obstacles are in :mod:`swarmlink.reproduce.ch4_flight`.

Fixed where the thesis is silent: dt = 0.05 s; units released at rest vertically from 4500 m; the
release pattern (three aircraft passes about 2.2 km out for §4.5.1, one pass for §4.5.2); ε_d = 1 m
for "z_cm reaches z_c"; δ for the bound from the X-swarm at release (δ + Δ = the smallest starting
spacing, Δ/δ 1 % above its minimum); k_F = 2√(m k_A l(γ)) + 1 everywhere (§4.5) with k_A the
stage's attraction weight; obstacle weight k_O (no value in the thesis) as written below.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swarmlink.errors import ParameterError
from swarmlink.laws import analysis, metrics
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area, FormationParams
from swarmlink.reproduce import Result, run
from swarmlink.reproduce.plots import draw_paths, new_figure, save
from swarmlink.reproduce.refsim import (
    FreeFall,
    Realism,
    RefSimConfig,
    RefSimResult,
    simulate,
)

DT_S = 0.05
M_KG = 100.0  # §4.5
RELEASE_ALT_M = 4500.0  # §4.5.1, §4.5.2
EPS_D_M = 1.0  # "infinitesimally small" circle about z_c (4.3.21), our choice
REALISTIC = Realism(
    gps_sigma_m=5.0, A_rh=0.53, C_dh=0.1
)  # §4.5: σ = 5 m, C_dh = 0.1, A_rh = 0.53 m²
F_MAX_N = M_KG * 19.0  # 2 g at 100 kg (§4.5)
FALL = FreeFall()  # m = 100 kg, ρ = 1.814, A_r = 1.57 m², C_d = 0.4 (§4.5)


def params_4(
    contour: Contour, k_A1: float, k_A2: float, k_R2: float, k_M: float, **kw: object
) -> FormationParams:
    """Two-stage weights with k_F = 2√(m k_A1 l(γ)) + 1 (§4.5); with k_A1 = 0 the run is stage 2 only
    and k_F follows k_A2 instead."""
    k_damp = k_A1 if k_A1 > 0 else k_A2
    return FormationParams(
        k_A1=k_A1,
        k_A2=k_A2,
        k_R2=k_R2,
        k_M=k_M,
        two_stage=k_A1 > 0,
        k_F=analysis.thesis_damping(M_KG, k_damp, contour.length),
        m=M_KG,
        **kw,
    )  # type: ignore[arg-type]


def release_451() -> np.ndarray:
    """34 units from three aircraft passes: 12 along y = 2200 m, 11 along x = ±2200 m, 300 m apart."""
    return np.r_[
        np.linspace(-1650, 1650, 12) + 2200j,
        -2200 + 1j * np.linspace(-1500, 1500, 11),
        2200 + 1j * np.linspace(-1500, 1500, 11),
    ]


def single_target(realistic: bool) -> RefSimConfig:
    """§4.5.1: N = 34, a = 3, c = 0.5, d = 300, k_A1 = 0.0025, k_A2 = 0.01, k_R2 = 1e5, k_M = 6e6."""
    shape = Contour.appendix_i(3, 1, 0.5, 300)
    p = params_4(shape, 0.0025, 0.01, 1e5, 6e6)
    if realistic:
        p = p.with_(F_max=F_MAX_N)
    z0 = release_451()
    return RefSimConfig(
        (Area(shape, p),),
        z0,
        np.zeros(z0.size, int),
        dt_s=DT_S,
        t_max_s=400.0,
        release_alt_m=RELEASE_ALT_M,
        vertical=FALL,
        realism=REALISTIC if realistic else Realism(),
        seed=1,
    )


def bound_for(cfg: RefSimConfig, area: int = 0) -> analysis.ConvergenceBound:
    """Lemma 4.3.4 / Prop 4.3.5 inputs read off the scenario's start (module doc for δ and ε_d)."""
    z0 = cfg.z0[np.flatnonzero(np.asarray(cfg.assignment) == area)]
    return analysis.convergence_from_release(z0, cfg.areas[area], EPS_D_M)


def spread_travel_m(res: RefSimResult) -> float:
    """Vertical travel until every unit is below 2 m/s horizontally (§4.5.1's "fully spread")."""
    t = metrics.convergence_time(res.t_s, res.speed, 2.0)
    return FALL.fallen_m(t) if math.isfinite(t) else math.nan


def _deploy_figure(
    out: Path,
    name: str,
    runs: dict[str, RefSimResult],
    contours: list[Contour],
    title: str,
    circles: list[tuple[complex, float]],
) -> str:
    fig, axes = new_figure(len(runs) + 1, 5.2, 5.0)
    for ax, (label, res) in zip(axes, runs.items(), strict=False):
        draw_paths(ax, res, contours, title=f"{title} — {label}", circles=circles)
    ax = axes[-1]
    for label, res in runs.items():
        flying = ~np.all(np.isnan(res.alt_m), axis=1)
        alt = np.nanmean(res.alt_m[flying], axis=1)
        ax.plot(res.t_s[flying], alt, label=f"{label}: mean altitude")
        for sw in res.switches:
            ax.plot(sw.t_s, sw.alt_m, "o", color="tab:red")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("altitude [m]")
    ax.set_title("descent; red dot = stage switch")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return save(fig, out, name)


@run("sec4.5.1", "§4.5.1 — 34 units into one area from 4500 m, ideal and realistic")
def sec4_5_1(out: Path) -> Result:
    ideal_cfg = single_target(False)
    ideal, real = simulate(ideal_cfg), simulate(single_target(True))
    shape = ideal_cfg.areas[0].contour
    b = bound_for(ideal_cfg)
    h_thesis, h_corr = FALL.fallen_m(b.thesis_s), FALL.fallen_m(b.corrected_s)
    inside = [metrics.inside_fraction(shape, r.final_z) for r in (ideal, real)]
    sw = [r.switches[0].travel_m for r in (ideal, real)]
    spread = [spread_travel_m(r) for r in (ideal, real)]
    name = _deploy_figure(
        out,
        "sec4_5_1.png",
        {"ideal": ideal, "realistic": real},
        [shape],
        "§4.5.1",
        [ideal_cfg.areas[0].circle],
    )
    holds = inside == [1.0, 1.0] and max(sw) < h_corr and sw[1] > sw[0]
    return Result(
        thesis_says="bound 3167 m; stage switch after 757 m (ideal), 1584 m (realistic); all inside; "
        "< 2 m/s after 2798 m / 4289 m",
        measured=f"bound {h_thesis:.0f} m (thesis' λ1 form), {h_corr:.0f} m (corrected); switch after "
        f"{sw[0]:.0f} m (ideal), {sw[1]:.0f} m (realistic); inside {inside[0]:.0%} / {inside[1]:.0%}; "
        f"< 2 m/s after {spread[0]:.0f} m / {spread[1]:.0f} m",
        tolerance="every unit inside at touchdown, switch above the corrected bound, realistic switch later "
        "than ideal; absolute metres differ because the thesis does not give its release positions",
        holds=bool(holds),
        why="release pattern is ours (2.2 km out); the thesis' is unstated, so metres are not comparable 1:1",
        figures=(name,),
    )


def two_targets(realistic: bool, k_A1_shape2: float = 0.0005) -> RefSimConfig:
    """§4.5.2 (Table 4.3): 34 units to shape 1 (a=3, c=0.5, d=250, k_A1=0.0025), 20 to shape 2
    (a=5, c=0.5, d=100, k_A1=0.0005); k_A2 = 0.01, k_R2 = 2e4, k_M = 6e6; released as
    a 470 m grid west of the areas, its 20 northernmost units to shape 2."""
    s1 = Contour.appendix_i(3, 1, 0.5, 250)
    s2 = Contour.appendix_i(5, 1, 0.5, 100, center=400 + 1900j)
    extra = {"F_max": F_MAX_N} if realistic else {}
    areas = (
        Area(s1, params_4(s1, 0.0025, 0.01, 2e4, 6e6, **extra)),
        Area(s2, params_4(s2, k_A1_shape2, 0.01, 2e4, 6e6, **extra)),
    )
    col, row = np.divmod(np.arange(54), 9)
    z0 = -2800 + 470.0 * col + 1j * (-1300 + 470.0 * row)  # a 6 × 9 salvo, 470 m apart
    assignment = np.zeros(54, int)
    assignment[np.argsort(z0.imag, kind="stable")[34:]] = 1  # the 20 northernmost go to shape 2
    return RefSimConfig(
        areas,
        z0,
        assignment,
        dt_s=DT_S,
        t_max_s=400.0,
        release_alt_m=RELEASE_ALT_M,
        vertical=FALL,
        realism=REALISTIC if realistic else Realism(),
        seed=2,
    )


@run("sec4.5.2", "§4.5.2 — 34 + 20 units into two areas from one pass, ideal and realistic")
def sec4_5_2(out: Path) -> Result:
    cfg = two_targets(False)
    ideal, real = simulate(cfg), simulate(two_targets(True))
    try:
        bounds = [bound_for(cfg, a) for a in (0, 1)]
        h_thesis = max(FALL.fallen_m(b.thesis_s) for b in bounds)
        h_corr = max(FALL.fallen_m(b.corrected_s) for b in bounds)
        bound_text = f"bound {h_thesis:.0f} m (thesis' form), {h_corr:.0f} m (corrected)"
    except ParameterError as err:  # the X-swarm condition (a4 > 0) fails for this release
        h_corr, bound_text = math.inf, f"no bound: {err}"
    contours = [a.contour for a in cfg.areas]

    def inside(res: RefSimResult) -> float:
        fz = res.final_z
        return float(
            np.mean([contours[a].winding_number([fz[k]])[0] for k, a in enumerate(res.area_of)])
        )

    strong = simulate(two_targets(False, k_A1_shape2=0.0025))
    ins = [inside(r) for r in (ideal, real, strong)]

    def switched(res: RefSimResult) -> str:
        return (
            ", ".join(f"shape {s.area + 1} after {s.travel_m:.0f} m" for s in res.switches)
            or "none"
        )

    n2 = int(np.sum(np.asarray(cfg.assignment) == 1))
    p2 = cfg.areas[1].params
    r_eq = analysis.stage1_cluster_radius(n2, p2.k_M, p2.k_A1, contours[1].length)
    name = _deploy_figure(
        out,
        "sec4_5_2.png",
        {"ideal": ideal, "realistic": real, "k_A1 = 0.0025 for shape 2": strong},
        contours,
        "§4.5.2",
        [a.circle for a in cfg.areas],
    )
    holds = ins[:2] == [1.0, 1.0] and len(ideal.switches) == 2
    return Result(
        thesis_says="bound 3304 m; switch after 1055 m (ideal), 2183 m (realistic); all inside",
        measured=f"{bound_text}; switches: ideal {switched(ideal)}; realistic {switched(real)}; "
        "each unit in its "
        f"own area: {ins[0]:.0%} ideal, {ins[1]:.0%} realistic; with k_A1 = 0.0025 for shape 2: {ins[2]:.0%} "
        f"({switched(strong)})",
        tolerance="every unit inside its assigned area at touchdown, both areas switching",
        holds=bool(holds),
        why=f"with Table 4.3's k_A1 = 0.0005, shape 2's 20 units gather in a disc of ≈ {r_eq:.0f} m "
        f"(F_A1 against k_M = {p2.k_M:g}) that never fits its {cfg.areas[1].circle[1]:.0f} m stage-1 "
        "circle, so shape 2 "
        "never switches and its units land around the F_A1 equilibrium",
        figures=(name,),
    )


def arbitrary_shape() -> Contour:
    """A 234-point bean-shaped area (our stand-in for Fig 4.13's hand-drawn outline)."""
    th = np.linspace(0, 2 * np.pi, 234, endpoint=False)
    r = 700 * (1 + 0.35 * np.cos(2 * th) + 0.15 * np.sin(3 * th) + 0.08 * np.cos(5 * th + 0.5))
    z = r * np.exp(1j * th)
    z = 0.6 * z.real + 1j * z.imag
    return Contour(z - 1.6 * 700 * (z.imag / 700) ** 2, name="234-point area")


def point_shape_run() -> RefSimConfig:
    """§4.5.3: 65 units, weights by :func:`analysis.suggest_params` (the thesis gives none)."""
    shape = arbitrary_shape()
    sug = analysis.suggest_params(shape, 65, m=M_KG)
    rng = np.random.default_rng(3)
    z0 = 2600 * np.exp(1j * rng.uniform(-0.6, 0.6, 65)) + rng.uniform(-400, 400, 65) * (1 + 1j)
    return RefSimConfig(
        (Area(shape, sug.params),),
        z0,
        np.zeros(65, int),
        dt_s=DT_S,
        t_max_s=400.0,
        release_alt_m=RELEASE_ALT_M,
        vertical=FALL,
        seed=3,
    )


@run("sec4.5.3", "§4.5.3 — 65 units into a 234-point area")
def sec4_5_3(out: Path) -> Result:
    cfg = point_shape_run()
    res = simulate(cfg)
    shape = cfg.areas[0].contour
    fz = res.final_z
    name = _deploy_figure(
        out, "sec4_5_3.png", {"ideal": res}, [shape], "§4.5.3", [cfg.areas[0].circle]
    )
    ins = metrics.inside_fraction(shape, fz)
    return Result(
        thesis_says="all 65 inside the point-generated shape",
        measured=f"inside {ins:.0%}; min separation {metrics.min_separation(fz):.0f} m; hex ratio "
        f"{metrics.hex_ratio(shape, fz):.2f}; coverage {metrics.coverage_fraction(shape, fz):.0%}",
        tolerance="every unit inside at touchdown",
        holds=ins == 1.0,
        figures=(name,),
    )


@run("lemma4.3.4", "Lemma 4.3.4 — is the thesis' time-of-convergence bound conservative?")
def lemma_4_3_4(out: Path) -> Result:
    cfg = single_target(False)
    b = bound_for(cfg)
    chk = analysis.lemma_4_3_4_check(b.centre, EPS_D_M)
    sim = simulate(cfg)
    t_sw = sim.switches[0].t_s
    mode = b.centre
    t = np.linspace(0, max(chk["corrected_s"] * 1.2, 1.0), 400)
    fig, (ax,) = new_figure(1, 6.5, 4.5)
    ax.semilogy(t, np.abs(mode.phi(t)), label="exact ε(t) of 4.3.17")
    ax.semilogy(
        t, mode.c1 * np.exp(mode.lambda_fast * t), "--", label="thesis: c1·e^{λ1 t} (fast root)"
    )
    ax.semilogy(
        t, mode.c1 * np.exp(mode.lambda_slow * t), ":", label="corrected: c1·e^{λ2 t} (slow root)"
    )
    ax.axhline(EPS_D_M, color="k", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|z_cm − z_c| [m]")
    ax.set_title("§4.5.1 centre-of-mass mode: the thesis' envelope falls below the solution")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    conservative = chk["thesis_s"] >= chk["exact_s"]
    holds = (not conservative) and chk["corrected_s"] >= chk["exact_s"] and b.corrected_s >= t_sw
    return Result(
        thesis_says="t_c < ln(ε_d/c1)/λ1 + ln(r_c/c3)/λ3 with λ1 the fast root (4.3.23)",
        measured=f"centre mode to ε_d = 1 m: thesis {chk['thesis_s']:.1f} s < exact {chk['exact_s']:.1f} s ≤ "
        f"corrected {chk['corrected_s']:.1f} s; whole t_m: thesis {b.thesis_s:.1f} s, corrected "
        f"{b.corrected_s:.1f} s, simulated switch {t_sw:.1f} s",
        tolerance="exact ODE solution (bisection to 1e-9 s); the claim fails if thesis < exact",
        holds=bool(holds),
        why="the thesis' bound is not conservative: it pairs the slow mode's c1 with the fast root; "
        "the corrected bound (slow root) is, and it is what swarmlink uses for release altitude",
        figures=(save(fig, out, "lemma4_3_4.png"),),
    )
