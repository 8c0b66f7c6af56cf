"""Scores of a deployment: are the units inside, apart, and evenly spread? Pure numpy.

The hexagonal lattice is the reference of "evenly": N points covering area A on a hex lattice have
spacing a = √(2A/(√3 N)), so ``hex_ratio`` = mean nearest-neighbour distance / a is 1 for a perfect
lattice (edge effects make a good spread land a little below or above 1).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from swarmlink.errors import ParameterError
from swarmlink.laws.analysis import hex_spacing
from swarmlink.laws.contour import Contour


def _points(z: npt.ArrayLike) -> np.ndarray:
    zz = np.asarray(z, dtype=np.complex128).ravel()
    if not np.all(np.isfinite(zz)):
        raise ParameterError("positions: a position is not finite")
    return zz


def inside_fraction(contour: Contour, z: npt.ArrayLike) -> float:
    """Fraction of positions with winding number 1 (boundary counts as inside)."""
    zz = _points(z)
    if zz.size == 0:
        raise ParameterError("inside_fraction: no positions")
    return float(contour.winding_number(zz).mean())


def nearest_neighbour(z: npt.ArrayLike) -> np.ndarray:
    """Distance from each point to its nearest other point, metres."""
    zz = _points(z)
    if zz.size < 2:
        raise ParameterError("nearest_neighbour: need at least 2 positions")
    d, _ = cKDTree(np.c_[zz.real, zz.imag]).query(np.c_[zz.real, zz.imag], k=2)
    return d[:, 1]


def min_separation(z: npt.ArrayLike) -> float:
    """Smallest pairwise distance, metres."""
    return float(nearest_neighbour(z).min())


def nn_stats(z: npt.ArrayLike) -> tuple[float, float]:
    """(mean, coefficient of variation) of nearest-neighbour distances; CV 0 is perfectly even."""
    nn = nearest_neighbour(z)
    mean = float(nn.mean())
    return mean, float(nn.std() / mean) if mean > 0 else math.inf


def hex_ratio(contour: Contour, z: npt.ArrayLike) -> float:
    """Mean nearest-neighbour distance ÷ the hexagonal spacing √(2A/(√3·N))."""
    zz = _points(z)
    mean, _ = nn_stats(zz)
    return mean / hex_spacing(contour.area, zz.size)


def coverage_fraction(
    contour: Contour, z: npt.ArrayLike, radius_m: float | None = None, grid: int = 200
) -> float:
    """Fraction of the area within ``radius_m`` of some unit, on a ``grid``×``grid`` sample.

    Default radius: the circumradius of a hexagonal cell, a/√3, so a perfect lattice covers
    everything and gaps show up as uncovered area.
    """
    zz = _points(z)
    if zz.size == 0:
        raise ParameterError("coverage_fraction: no positions")
    r = hex_spacing(contour.area, zz.size) / math.sqrt(3) if radius_m is None else radius_m
    if not r > 0:
        raise ParameterError(f"radius_m={radius_m!r}: expected > 0")
    x0, x1 = contour.z.real.min(), contour.z.real.max()
    y0, y1 = contour.z.imag.min(), contour.z.imag.max()
    gx, gy = np.meshgrid(np.linspace(x0, x1, grid), np.linspace(y0, y1, grid))
    g = (gx + 1j * gy).ravel()
    g = g[contour.winding_number(g).astype(bool)]
    d, _ = cKDTree(np.c_[zz.real, zz.imag]).query(np.c_[g.real, g.imag])
    return float(np.mean(d <= r))


def area_samples(contour: Contour, grid: int = 120, holes: tuple[Contour, ...] = ()) -> np.ndarray:
    """Points of the area on a ``grid``×``grid`` lattice over its bounding box, minus ``holes``
    (obstacles): what the coverage cost averages over."""
    x0, x1 = contour.z.real.min(), contour.z.real.max()
    y0, y1 = contour.z.imag.min(), contour.z.imag.max()
    gx, gy = np.meshgrid(np.linspace(x0, x1, grid), np.linspace(y0, y1, grid))
    g = (gx + 1j * gy).ravel()
    keep = contour.winding_number(g).astype(bool)
    for h in holes:
        keep &= ~h.winding_number(g).astype(bool)
    if not keep.any():
        raise ParameterError(f"area_samples: no lattice point inside {contour.name}")
    return g[keep]


def coverage_cost(samples: npt.ArrayLike, z: npt.ArrayLike) -> float:
    """Mean distance from a point of the area to its nearest unit, metres: the quantity a
    centroidal Voronoi tessellation (CVT) minimises (Du, Faber, Gunzburger 1999, with |·|¹)."""
    g, zz = _points(samples), _points(z)
    if zz.size == 0 or g.size == 0:
        raise ParameterError("coverage_cost: need units and samples")
    d, _ = cKDTree(np.c_[zz.real, zz.imag]).query(np.c_[g.real, g.imag])
    return float(d.mean())


def lloyd(samples: npt.ArrayLike, n: int, rng: np.random.Generator, iterations: int = 100
          ) -> np.ndarray:
    """A near-optimal placement of ``n`` units over ``samples``: Lloyd's iteration, each unit
    moved to the centroid of the samples nearest it, started from ``n`` distinct samples drawn by
    ``rng``. A centroid outside a non-convex area is pulled to the cell's nearest sample, so
    every unit stays in the area."""
    g = _points(samples)
    if not 1 <= n <= g.size:
        raise ParameterError(f"lloyd: n={n} for {g.size} samples")
    z = g[rng.choice(g.size, n, replace=False)]
    pts = np.c_[g.real, g.imag]
    samples_tree = cKDTree(pts)
    step = float(np.min(np.abs(g[1:] - g[0]))) if g.size > 1 else 0.0  # the lattice spacing
    for _ in range(iterations):
        _, owner = cKDTree(np.c_[z.real, z.imag]).query(pts)
        new = z.copy()
        for k in range(n):
            cell = g[owner == k]
            if cell.size:
                c = complex(cell.mean())
                gap, _ = samples_tree.query([c.real, c.imag])
                inside = gap <= 1.5 * step  # else the centroid fell outside a non-convex area
                new[k] = c if inside else cell[int(np.argmin(np.abs(cell - c)))]
        if np.max(np.abs(new - z)) < 1e-3:
            return new
        z = new
    return z


def cvt_ratio(samples: npt.ArrayLike, z: npt.ArrayLike, reference: npt.ArrayLike) -> float:
    """The swarm's coverage cost ÷ that of a ``reference`` placement of as many units (Lloyd's):
    1 is as good as the optimum this module finds, 1.3 is 30 % farther on average."""
    return coverage_cost(samples, z) / coverage_cost(samples, reference)


def convergence_time(t_s: npt.ArrayLike, speed_m_s: npt.ArrayLike, threshold_m_s: float) -> float:
    """First time after which every unit's speed stays below ``threshold_m_s`` (the thesis uses
    2 m/s, §4.5.1); NaN if that never happens. ``speed_m_s`` is (T, N), NaN for absent units."""
    t = np.asarray(t_s, float)
    s = np.asarray(speed_m_s, float)
    if s.ndim != 2 or s.shape[0] != t.size:
        raise ParameterError(f"speed_m_s: expected shape ({t.size}, N), got {s.shape}")
    over = np.nanmax(np.where(np.isnan(s), -np.inf, s), axis=1) >= threshold_m_s
    if not over.any():
        return float(t[0])
    last = int(np.flatnonzero(over)[-1])
    return float(t[last + 1]) if last + 1 < t.size else math.nan
