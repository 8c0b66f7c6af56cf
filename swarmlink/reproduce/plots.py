"""Pictures for the reproduction report: one look should say where the area is, where units came
from, where the stage switched and where they landed."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from swarmlink.laws.contour import Contour
from swarmlink.reproduce.refsim import RefSimResult


def new_figure(
    ncols: int = 1, width_in: float = 6.0, height_in: float = 5.5
) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width_in * ncols, height_in), layout="constrained")
    axes = [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]
    return fig, axes


def draw_contour(ax: Axes, contour: Contour, label: str | None, **kw: object) -> None:
    xy = np.r_[contour.as_xy(), contour.as_xy()[:1]]
    ax.plot(xy[:, 0], xy[:, 1], label=label, **kw)  # type: ignore[arg-type]


def draw_areas(
    ax: Axes,
    contours: Sequence[Contour],
    obstacles: Sequence[Contour] = (),
    circles: Sequence[tuple[complex, float]] = (),
) -> None:
    """Deployment areas (green), obstacles (grey, filled) and stage-1 circles (dotted)."""
    for k, c in enumerate(contours):
        draw_contour(ax, c, "deployment area" if k == 0 else None, color="tab:green", lw=2)
    for k, o in enumerate(obstacles):
        draw_contour(ax, o, "obstacle" if k == 0 else None, color="tab:gray", lw=1.5)
        ax.fill(o.z.real, o.z.imag, color="0.85", zorder=0)
    for k, (centre, radius) in enumerate(circles):
        ring = centre + radius * np.exp(1j * np.linspace(0, 2 * np.pi, 200))
        ax.plot(
            ring.real,
            ring.imag,
            ":",
            color="tab:green",
            lw=1,
            label="stage-1 circle" if k == 0 else None,
        )


def draw_paths(
    ax: Axes,
    res: RefSimResult,
    contours: Sequence[Contour],
    *,
    obstacles: Sequence[Contour] = (),
    title: str = "",
    circles: Sequence[tuple[complex, float]] = (),
) -> None:
    """Area(s), obstacles, paths, release (×), stage switch (red •) and deployed positions (black •)."""
    draw_areas(ax, contours, obstacles, circles)
    z = res.z
    for j in range(z.shape[1]):
        ax.plot(z[:, j].real, z[:, j].imag, color="tab:blue", lw=0.6, alpha=0.6)
    first = np.array([z[np.flatnonzero(~np.isnan(z[:, j]))[0], j] for j in range(z.shape[1])])
    ax.plot(first.real, first.imag, "x", color="tab:blue", ms=6, label="release / start")
    for k, sw in enumerate(res.switches):
        ax.plot(
            sw.z.real,
            sw.z.imag,
            "o",
            color="tab:red",
            ms=4,
            label="stage switch" if k == 0 else None,
        )
    fz = res.final_z
    ok = ~np.isnan(fz)
    ax.plot(
        fz[ok].real, fz[ok].imag, "o", color="black", ms=4, label="deployed (touchdown / final)"
    )
    if res.removed:
        lost = np.array([z[np.flatnonzero(~np.isnan(z[:, j]))[-1], j] for j in res.removed])
        ax.plot(lost.real, lost.imag, "+", color="tab:red", ms=9, mew=2, label="lost unit")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)


def draw_series(
    ax: Axes,
    x: np.ndarray,
    ys: np.ndarray,
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    labels: Sequence[str] | None = None,
) -> None:
    ys = np.atleast_2d(ys.T).T if ys.ndim == 1 else ys
    for j in range(ys.shape[1]):
        ax.plot(x, ys[:, j], lw=1, label=None if labels is None else labels[j])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if labels is not None:
        ax.legend(fontsize=7)


def save(fig: Figure, out: Path, name: str) -> str:
    fig.savefig(out / name, dpi=110)
    return name
