"""Chapter 4 runs in flight (docs/theory.md §16), in the planar point-mass world: a shape change
(§4.5.4) and units added and lost (§4.5.5) at dt = 0.1 s, twice
:data:`~swarmlink.reproduce.ch4.DT_S` (long, slow-moving runs), from start positions spread inside
the first shape; obstacles on the way in (§4.4.3) at ``DT_S``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmlink.laws import metrics
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area
from swarmlink.reproduce import Result, run
from swarmlink.reproduce.ch4 import DT_S, params_4
from swarmlink.reproduce.plots import draw_paths, new_figure, save
from swarmlink.reproduce.refsim import (
    AddUnits,
    RefSimConfig,
    RefSimResult,
    RemoveUnits,
    ShapeChange,
    simulate,
)


def _settled_in(contour: Contour, n: int, seed: int) -> np.ndarray:
    """Start positions spread inside a contour (random, at least 20 m apart)."""
    rng = np.random.default_rng(seed)
    pts: list[complex] = []
    x0, x1, y0, y1 = (
        contour.z.real.min(),
        contour.z.real.max(),
        contour.z.imag.min(),
        contour.z.imag.max(),
    )
    while len(pts) < n:
        p = complex(rng.uniform(x0, x1), rng.uniform(y0, y1))
        if (
            contour.winding_number([p])[0]
            and contour.distance_to_boundary([p])[0] > 10
            and all(abs(p - q) > 20 for q in pts)
        ):
            pts.append(p)
    return np.array(pts)


def shape_transition() -> RefSimConfig:
    """§4.5.4 (Table 4.4): 20 units spread in a heptagon (a=7, c=1, d=45) for 150 s, then the area
    becomes a triangle (a=3, c=0.8, d=130); k_A2 = 4e-3, k_R2 = 5.2e3, k_M = 5.9e5; stage 2 only."""
    hept = Contour.appendix_i(7, 1, 1.0, 45)
    tri = Contour.appendix_i(3, 1, 0.8, 130)
    p = params_4(hept, 0.0, 4e-3, 5.2e3, 5.9e5)
    p_tri = params_4(tri, 0.0, 4e-3, 5.2e3, 5.9e5)
    return RefSimConfig(
        (Area(hept, p),),
        _settled_in(hept, 20, 4),
        np.zeros(20, int),
        dt_s=DT_S * 2,
        t_max_s=600.0,
        events=(ShapeChange(150.0, 0, tri, p_tri),),
    )


def _final_inside(res: RefSimResult, contour: Contour) -> tuple[float, np.ndarray]:
    fz = res.final_z[~np.isnan(res.final_z)]
    return metrics.inside_fraction(contour, fz), fz


@run("sec4.5.4", "§4.5.4 — heptagon to triangle in flight")
def sec4_5_4(out: Path) -> Result:
    cfg = shape_transition()
    res = simulate(cfg)
    tri = cfg.events[0].contour  # type: ignore[union-attr]
    ins, fz = _final_inside(res, tri)
    fig, (ax,) = new_figure(1)
    draw_paths(ax, res, [cfg.areas[0].contour, tri], title="§4.5.4: heptagon → triangle")
    return Result(
        thesis_says="the swarm re-forms inside the new triangle and redistributes",
        measured=f"inside the triangle {ins:.0%}; min separation {metrics.min_separation(fz):.0f} m; "
        f"hex ratio {metrics.hex_ratio(tri, fz):.2f}",
        tolerance="every unit inside the triangle 450 s after the change",
        holds=ins == 1.0,
        figures=(save(fig, out, "sec4_5_4.png"),),
    )


def add_remove(kind: str) -> RefSimConfig:
    """§4.5.5 (Table 4.5): a = 6, c = 0.5, d = 55, k_A2 = 4e-3; add: k_R2 = 6.2e3, k_M = 5e5 (6 join);
    remove: k_R2 = 7e3, k_M = 9e5 (6 lost); 20 units spread first for 150 s."""
    shape = Contour.appendix_i(6, 1, 0.5, 55)
    k_R2, k_M = (6.2e3, 5e5) if kind == "add" else (7e3, 9e5)
    p = params_4(shape, 0.0, 4e-3, k_R2, k_M)
    ev = (
        AddUnits(150.0, 0, tuple(700 * np.exp(1j * np.linspace(-0.4, 0.4, 6))))
        if kind == "add"
        else RemoveUnits(150.0, (0, 2, 4, 6, 8, 10))
    )
    return RefSimConfig(
        (Area(shape, p),),
        _settled_in(shape, 20, 5),
        np.zeros(20, int),
        dt_s=DT_S * 2,
        t_max_s=600.0,
        events=(ev,),
    )


@run("sec4.5.5", "§4.5.5 — units added and lost in flight")
def sec4_5_5(out: Path) -> Result:
    fig, axes = new_figure(2)
    texts, ok = [], True
    for ax, kind in zip(axes, ("add", "remove"), strict=True):
        cfg = add_remove(kind)
        res = simulate(cfg)
        shape = cfg.areas[0].contour
        ins, fz = _final_inside(res, shape)
        ok &= ins == 1.0
        texts.append(
            f"{kind}: {fz.size} units, inside {ins:.0%}, hex ratio {metrics.hex_ratio(shape, fz):.2f}"
        )
        draw_paths(ax, res, [shape], title=f"§4.5.5: 6 units {'join' if kind == 'add' else 'lost'}")
    return Result(
        thesis_says="the remaining / enlarged swarm re-distributes inside the area",
        measured="; ".join(texts),
        tolerance="every unit inside 450 s after the disturbance",
        holds=bool(ok),
        figures=(save(fig, out, "sec4_5_5.png"),),
    )


# Table 4.2 gives no k_f: ground robots that arrive by t ≈ 1000 s (Fig 4.5) are heavily damped, so
# velocity follows force/k_F and nothing overshoots into an obstacle.
K_F_ROBOT = 1000.0  # N·s/m
# Table 4.2 gives no k_AC either; without the anti-chattering term (4.4.5) units pushed out by the
# crowd can rest just outside the line, the chattering §4.4.1 describes.
K_AC = 1e4
# Obstacle weight (not in the thesis): ~1.6e4 N at 10 m from a wall, beating the attraction from
# 1.4 km, yet ~70 N at 150 m, so an obstacle inside the area does not push units out of it.
K_O = 1e6


def obstacle_case(case: str) -> tuple[RefSimConfig, tuple[Contour, ...], Contour]:
    """§4.4.3 (Tables 4.1–4.2). (a) a convoy line of 12 behind two obstacles; (b) 16 units scattered about the
    area, two obstacles outside and one inside it. Positions of the obstacles are ours."""
    if case == "a":
        target = Contour.appendix_i(5, 1, 0.5, 80)
        obs = (
            Contour.appendix_i(3, 1, 0.0, 30, center=-350 - 700j),
            Contour.appendix_i(4, 1, 0.0, 70, center=300 - 750j),
        )
        z0 = np.linspace(-1200, 1200, 12) - 1400j
        k_M = 7e5
    else:
        target = Contour.appendix_i(5, 1, 0.5, 50)
        obs = (
            Contour.appendix_i(3, 1, 0.0, 30, center=600 + 300j),
            Contour.appendix_i(4, 1, 0.5, 20, center=-500 - 450j),
            Contour.appendix_i(4, 1, 0.2, 20, center=0j),
        )
        rng = np.random.default_rng(6)
        z0 = 1100 * np.exp(1j * rng.uniform(0, 2 * np.pi, 16)) * rng.uniform(0.8, 1.2, 16)
        k_M = 5e5
    k_a = 5e-3
    p = params_4(target, 0.0, k_a, 5e3, k_M, k_O=K_O, k_AC=K_AC).with_(k_F=K_F_ROBOT)
    cfg = RefSimConfig(
        (Area(target, p),),
        z0,
        np.zeros(z0.size, int),
        dt_s=DT_S,
        t_max_s=1000.0,
        obstacles=obs,
        record_every=4,
    )
    return cfg, obs, target


def entered_obstacle(res: RefSimResult, obstacles: tuple[Contour, ...]) -> int:
    """How many (step, unit) samples lie inside any obstacle."""
    z = res.z[~np.isnan(res.z)]
    return int(sum(o.winding_number(z).sum() for o in obstacles))


@run("sec4.4.3", "§4.4.3 — obstacles avoided on the way in (Tables 4.1–4.2)")
def sec4_4_3(out: Path) -> Result:
    fig, axes = new_figure(2)
    texts, ok = [], True
    for ax, case in zip(axes, ("a", "b"), strict=True):
        cfg, obs, target = obstacle_case(case)
        res = simulate(cfg)
        hits = entered_obstacle(res, obs)
        ins = metrics.inside_fraction(target, res.z[-1])
        ok &= hits == 0 and ins == 1.0
        texts.append(
            f"({case}) samples inside an obstacle: {hits}; inside the area at t = 1000 s: {ins:.0%}"
        )
        draw_paths(ax, res, [target], obstacles=obs, title=f"§4.4.3 case ({case})")
    return Result(
        thesis_says="obstacles avoided, shape formed by t = 1000 s",
        measured="; ".join(texts),
        tolerance="no recorded position inside an obstacle (every 4th step, 0.2 s) and all inside at 1000 s",
        holds=bool(ok),
        figures=(save(fig, out, "sec4_4_3.png"),),
    )
