"""Chapter 3 runs (docs/theory.md §16): the single-stage controller in the planar point-mass world.

The thesis leaves the mass, the time step and the start positions of chapter 3 unstated. Fixed
here: m = 1 kg, dt = 0.05 s, starts as written in each builder. Step counts therefore compare to
the thesis' only through this choice of dt.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swarmlink.laws import analysis, forces, metrics
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area, FormationParams
from swarmlink.reproduce import Result, run
from swarmlink.reproduce.plots import draw_paths, draw_series, new_figure, save
from swarmlink.reproduce.refsim import (
    AddUnits,
    RefSimConfig,
    RefSimResult,
    RemoveUnits,
    ShapeChange,
    simulate,
)

DT_S = 0.05  # chosen time step, s (unstated in the thesis)
M_KG = 1.0  # chosen mass, kg (unstated in chapter 3)


def shape_3_3() -> Contour:
    """a = 5, b = 1, c = 0.7, d = 60 (Figs 3.3–3.12)."""
    return Contour.appendix_i(5, 1, 0.7, 60)


def params_3_3() -> FormationParams:
    """k_a = 0.004, k_r = 4000, k_m = 60000, k_f = 9 (Figs 3.3–3.12)."""
    return FormationParams(
        k_A1=0.0, k_A2=0.004, k_R2=4000.0, k_M=60000.0, k_F=9.0, m=M_KG, two_stage=False
    )


def config(
    contour: Contour, params: FormationParams, z0: np.ndarray, steps: int, **kw: object
) -> RefSimConfig:
    return RefSimConfig(
        (Area(contour, params),),
        np.asarray(z0, complex),
        np.zeros(len(z0), int),
        dt_s=DT_S,
        t_max_s=steps * DT_S,
        **kw,  # type: ignore[arg-type]
    )


def four_units() -> RefSimConfig:
    """Fig 3.4: four robots from the corners of the picture, 600 steps."""
    z0 = np.array([-600 - 500j, 600 - 400j, -500 + 300j, 550 + 350j])
    return config(shape_3_3(), params_3_3(), z0, 600)


def settle_step(res: RefSimResult, frac: float = 0.01) -> int:
    """First step after which every unit's speed stays below ``frac`` of the run's peak speed
    (:func:`metrics.convergence_time` on the step index; the run's length if it never settles)."""
    steps = len(res.speed)
    t = metrics.convergence_time(np.arange(steps), res.speed, frac * np.nanmax(res.speed))
    return steps if math.isnan(t) else int(t)


@run("fig3.3-3.5", "Figs 3.3–3.5 — artificial forces, one and four units (a=5, c=0.7, d=60)")
def fig3_3(out: Path) -> Result:
    shape = shape_3_3()
    one = simulate(config(shape, params_3_3(), np.array([-600 + 0j]), 8000))
    four = simulate(four_units())
    settle = settle_step(four)
    inside = metrics.inside_fraction(shape, four.z[-1])
    one_end = one.z[-1, 0]
    fig, (a0, a1, a2, a3) = new_figure(4, 4.6, 4.4)
    x = one.z[:, 0].real + 600
    zs = one.z[:, 0]
    n = shape.winding_number(zs)
    p = params_3_3()
    draw_series(
        a0,
        x,
        np.c_[
            np.abs(forces.attraction(zs, shape, p.k_A2, n)),
            np.abs(forces.contour_repulsion(zs, shape, p.k_R2, n)),
            np.abs(forces.damping(one.v[:, 0], p.k_F)),
        ],
        xlabel="travel along x [m]",
        ylabel="|force| [N]",
        title="Fig 3.3: one unit along the x axis",
        labels=["F_a attraction", "F_r contour repulsion", "F_f damping"],
    )
    draw_paths(a1, four, [shape], title="Fig 3.4(a): four units")
    steps = np.arange(four.t_s.size)
    draw_series(
        a2,
        steps,
        np.abs(four.u),
        xlabel="time step (dt = 0.05 s)",
        ylabel="|resultant force| [N]",
        title="Fig 3.4(b): resultant force",
        labels=[f"unit {k + 1}" for k in range(4)],
    )
    draw_series(
        a3,
        steps,
        four.speed,
        xlabel="time step (dt = 0.05 s)",
        ylabel="speed [m/s]",
        title=f"Fig 3.4(c): speed (settled at step {settle})",
        labels=[f"unit {k + 1}" for k in range(4)],
    )
    a3.axvline(settle, color="k", ls=":")
    name = save(fig, out, "fig3_3-3_5.png")
    holds = inside == 1.0 and settle <= 600 and abs(one_end) < 0.01 * 60
    return Result(
        thesis_says="forces and speeds reach zero by ≈ 450 steps; all four inside",
        measured=f"four units inside: {inside:.0%}; speed < 1 % of peak from step {settle}; "
        f"one unit settles at |z| = {abs(one_end):.2f} m from the centre",
        tolerance="settled (< 1 % of peak speed) within 600 steps: the step count scales with dt, "
        "which the thesis leaves unstated",
        holds=holds,
        why="" if holds else "did not settle inside within 600 steps",
        figures=(name,),
    )


def larger_swarm(n: int, radius_m: float, seed: int = 0) -> RefSimConfig:
    """Figs 3.8–3.9: n units on a ring of ``radius_m`` about the area (far or near start), jittered."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.1, 0.1, n)
    z0 = radius_m * np.exp(1j * ang) * rng.uniform(0.9, 1.1, n)
    return config(shape_3_3(), params_3_3(), z0, 2000)


def _spread(shape: Contour, z: np.ndarray) -> str:
    return (
        f"inside {metrics.inside_fraction(shape, z):.0%}, min separation {metrics.min_separation(z):.1f} m, "
        f"hex ratio {metrics.hex_ratio(shape, z):.2f}"
    )


@run("fig3.8-3.9", "Figs 3.8–3.9 — larger swarms from far and near starts")
def fig3_8(out: Path) -> Result:
    shape = shape_3_3()
    far, near = simulate(larger_swarm(20, 1500.0)), simulate(larger_swarm(20, 350.0, seed=1))
    fig, axes = new_figure(2)
    draw_paths(axes[0], far, [shape], title="Fig 3.8: 20 units from 1500 m")
    draw_paths(axes[1], near, [shape], title="Fig 3.9: 20 units from near the contour")
    ok = all(metrics.inside_fraction(shape, r.z[-1]) == 1.0 for r in (far, near))
    return Result(
        thesis_says="all inside and spread, from any start",
        measured=f"far: {_spread(shape, far.z[-1])}; near: {_spread(shape, near.z[-1])}",
        tolerance="every unit inside after 2000 steps (100 s); spread is shown, the thesis gives "
        "no number for it",
        holds=ok,
        figures=(save(fig, out, "fig3_8-3_9.png"),),
    )


def disturbed(kind: str) -> RefSimConfig:
    """Figs 3.10–3.12: 14 units settle for 1000 steps, then 5 join / 5 are lost / the shape changes."""
    base = larger_swarm(14, 900.0, seed=2)
    t = 1000 * DT_S
    if kind == "add":
        events: tuple = (AddUnits(t, 0, tuple(800 * np.exp(1j * np.linspace(0.3, 1.3, 5)))),)
    elif kind == "remove":
        events = (RemoveUnits(t, (0, 3, 6, 9, 12)),)
    else:
        events = (ShapeChange(t, 0, Contour.appendix_i(3, 1, 0.5, 110)),)
    return config(base.areas[0].contour, base.areas[0].params, base.z0, 2500, events=events)


@run("fig3.10-3.12", "Figs 3.10–3.12 — members added, lost, and a shape change")
def fig3_10(out: Path) -> Result:
    runs = {k: simulate(disturbed(k)) for k in ("add", "remove", "shape")}
    fig, axes = new_figure(3, 5.0, 4.8)
    shapes = {
        "add": shape_3_3(),
        "remove": shape_3_3(),
        "shape": runs["shape"].config.events[0].contour,
    }
    texts, ok = [], True
    for ax, (k, r) in zip(axes, runs.items(), strict=True):
        contours = [shapes[k]] if k != "shape" else [shape_3_3(), shapes[k]]
        draw_paths(
            ax,
            r,
            contours,
            title={
                "add": "Fig 3.10: 5 units join",
                "remove": "Fig 3.11: 5 units lost",
                "shape": "Fig 3.12: shape changes to a triangle",
            }[k],
        )
        fz = r.final_z[~np.isnan(r.final_z)]
        ok &= metrics.inside_fraction(shapes[k], fz) == 1.0
        texts.append(f"{k}: {fz.size} units, {_spread(shapes[k], fz)}")
    return Result(
        thesis_says="the swarm re-organises: all inside the (new) shape, spread again",
        measured="; ".join(texts),
        tolerance="every remaining unit inside 75 s after the disturbance",
        holds=bool(ok),
        figures=(save(fig, out, "fig3_10-3_12.png"),),
    )


def x_swarm_run() -> RefSimConfig:
    """Fig 3.15: a = 5, c = 0.5, d = 80, k_a = 7e-3, k_r = 5e3, k_m = 6e6, N = 14, spaced > 82 m,
    100 s. k_f = 2√(m k_a l) + 1 (Remark 3.2.1 plus the chapter-4 margin)."""
    shape = Contour.appendix_i(5, 1, 0.5, 80)
    k_f = analysis.thesis_damping(M_KG, 7e-3, shape.length)
    params = FormationParams(
        k_A1=0.0, k_A2=7e-3, k_R2=5e3, k_M=6e6, k_F=k_f, m=M_KG, two_stage=False
    )
    rows = np.arange(14) // 7
    z0 = -2500 - 1800j + (np.arange(14) % 7) * 90.0 + 1j * rows * 90.0
    return config(shape, params, z0, 2000)


def centre_error_rates(res: RefSimResult, contour: Contour) -> tuple[float, float, int, int]:
    """Mean exponential decay rate of ε = |z_cm − z_c| while all are outside, and after all are inside."""
    eps = np.abs(np.nanmean(res.z, axis=1) - contour.centroid)
    n_in = np.array([contour.winding_number(zz).sum() for zz in res.z])
    k_out = int(np.flatnonzero(n_in > 0)[0])  # first step with a unit inside
    k_in = int(np.flatnonzero(n_in == res.z.shape[1])[0])  # first step with all inside
    dt = res.config.dt_s
    rate_out = np.log(eps[0] / eps[k_out]) / (k_out * dt)
    tail = eps[k_in:]
    rate_in = np.log(tail[0] / tail[-1]) / ((tail.size - 1) * dt)
    return float(rate_out), float(rate_in), k_out, k_in


@run("fig3.15", "Fig 3.15 — X swarm, N = 14: centre error fast outside, slow inside")
def fig3_15(out: Path) -> Result:
    cfg = x_swarm_run()
    res = simulate(cfg)
    shape = cfg.areas[0].contour
    rate_out, rate_in, k_out, k_in = centre_error_rates(res, shape)
    eps = np.abs(np.nanmean(res.z, axis=1) - shape.centroid)
    fig, (a0, a1) = new_figure(2)
    draw_paths(a0, res, [shape], title="Fig 3.15(a): 14 units")
    draw_series(
        a1,
        res.t_s,
        eps,
        xlabel="t [s]",
        ylabel="|z_cm − z_c| [m]",
        title="Fig 3.15(b): centre error",
    )
    a1.set_yscale("log")
    a1.axvline(res.t_s[k_out], color="tab:red", ls=":", label="first unit inside")
    a1.axvline(res.t_s[k_in], color="k", ls=":", label="all inside")
    a1.legend(fontsize=7)
    holds = rate_out > 5 * rate_in and metrics.inside_fraction(shape, res.z[-1]) == 1.0
    return Result(
        thesis_says="centre error falls fast while the swarm is outside, slowly once inside",
        measured=f"decay rate outside {rate_out:.3f} /s, after all inside {rate_in:.4f} /s "
        f"(ratio {rate_out / max(rate_in, 1e-12):.0f}); all inside at t = {res.t_s[k_in]:.1f} s",
        tolerance="outside rate > 5 × inside rate: the thesis shows the contrast, not a number",
        holds=bool(holds),
        figures=(save(fig, out, "fig3_15.png"),),
    )


def symmetric_single(a: int) -> RefSimConfig:
    """Fig 3.17 / Prop 3.2.6: one unit inside a shape with a ≥ 2 symmetry axes, started off-centre."""
    return config(Contour.appendix_i(a, 1, 0.5, 60), params_3_3(), np.array([70 + 45j]), 8000)


@run("fig3.17", "Fig 3.17 — one unit settles where the symmetry axes cross (Prop 3.2.6)")
def fig3_17(out: Path) -> Result:
    fig, axes = new_figure(4, 4.0, 4.0)
    errs = {}
    for ax, a in zip(axes, (3, 4, 5, 6), strict=True):
        cfg = symmetric_single(a)
        res = simulate(cfg)
        errs[a] = abs(res.z[-1, 0] - cfg.areas[0].contour.centroid)
        draw_paths(
            ax, res, [cfg.areas[0].contour], title=f"a = {a}: {errs[a]:.2f} m from the centre"
        )
    holds = all(e < 0.01 * 60 for e in errs.values())
    return Result(
        thesis_says="a single member settles where the symmetry axes cross",
        measured=", ".join(f"a={a}: {e:.3f} m" for a, e in errs.items())
        + " from the axes' crossing",
        tolerance="within 1 % of d (0.6 m) after 400 s",
        holds=holds,
        figures=(save(fig, out, "fig3_17.png"),),
    )
