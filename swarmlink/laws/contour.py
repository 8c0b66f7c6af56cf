"""Deployment areas and obstacles: simple closed contours γ and the integrals the laws need.

A contour is K points z_k (complex, metres, counter-clockwise, not repeating the first point).
Contour integrals ∮ f(z)|dz| are sums Σ_k f(z_k) w_k with the trapezoidal arc weights
``w_k = (|z_k − z_{k−1}| + |z_{k+1} − z_k|)/2`` — the thesis' |dz| (docs/theory.md §3) shared between the two
segments at a vertex, so unevenly spaced point lists (GeoJSON, CSV) integrate without bias.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.validation import explain_validity

from swarmlink.errors import ContourError
from swarmlink.laws.geo import LocalFrame

#: Points closer than this fraction of the contour's diameter to the boundary count as inside, so
#: the winding number is the same on both sides of a measure-zero line (docs/theory.md §4).
BOUNDARY_TOL_REL = 1e-9


def _as_complex(points: npt.ArrayLike) -> np.ndarray:
    arr = np.asarray(points)
    if np.iscomplexobj(arr):
        return arr.astype(np.complex128).ravel()
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ContourError(
            f"contour points: expected complex (K,) or (K, 2) x/y, got shape {arr.shape}"
        )
    return arr[:, 0] + 1j * arr[:, 1]


class Contour:
    """A simple closed contour γ with its length l(γ), centroid z_c (3.2.1), r_c and winding number.

    Build it with :meth:`appendix_i`, :meth:`from_points`, :meth:`from_lonlat` or
    :meth:`from_geojson` (files are read by the scenario layer, :mod:`swarmlink.scenario.shapes`).
    Construction validates: fewer than 3 distinct points, zero area and self-intersection raise
    :class:`~swarmlink.errors.ContourError` (a ``ValueError``) saying which.
    """

    def __init__(
        self, points: npt.ArrayLike, *, name: str = "contour", max_segment_m: float | None = None
    ):
        z = _as_complex(points)
        self.name = name
        bad = np.flatnonzero(~np.isfinite(z))
        if bad.size:
            raise ContourError(f"{name}: point {int(bad[0])} is not finite ({z[bad[0]]})")
        if z.size >= 2 and z[0] == z[-1]:
            z = z[:-1]  # closed rings (GeoJSON) repeat the first point
        keep = np.r_[True, np.diff(z) != 0]  # drop consecutive duplicates
        z = z[keep]
        if z.size >= 2 and z[0] == z[-1]:
            z = z[:-1]
        if np.unique(z).size < 3:
            raise ContourError(f"{name}: need at least 3 distinct points, got {np.unique(z).size}")
        poly = shapely.Polygon(np.c_[z.real, z.imag])
        spread = np.linalg.svd(
            np.c_[z.real - z.real.mean(), z.imag - z.imag.mean()], compute_uv=False
        )
        if spread[1] <= 1e-12 * spread[0]:
            raise ContourError(f"{name}: zero area (all points on one line)")
        if not poly.is_valid:
            raise ContourError(f"{name}: not a simple closed contour ({explain_validity(poly)})")
        if shapely.is_ccw(poly.exterior) is False:
            z = z[::-1]
        if max_segment_m is not None:
            z = _subdivide(z, max_segment_m)
            poly = shapely.Polygon(np.c_[z.real, z.imag])
        self.z: np.ndarray = z
        self.z.setflags(write=False)
        self._poly = poly
        shapely.prepare(self._poly)

    # --- constructors -------------------------------------------------------------------------
    @classmethod
    def appendix_i(
        cls,
        a: int,
        b: float = 1.0,
        c: float = 0.0,
        d: float = 1.0,
        K: int = 1000,
        *,
        center: complex = 0j,
        rotation_rad: float = 0.0,
        name: str | None = None,
    ) -> Contour:
        """The thesis' shape function (Appendix I, eqs. 6.0.1–6.0.2) sampled at K equal steps in θ.

        ``Re γ = d((a−b)cos θ + c cos((a−b)θ/b))``, ``Im γ = d((a−b)sin θ − c sin((a−b)θ/b))``:
        a edges, b = 1 for a simple contour, c smoothness (0 circle, 1 sharp, > 1 winding), d size.
        """
        for key, val in (("a", a), ("b", b), ("c", c), ("d", d)):
            if not math.isfinite(val):
                raise ContourError(f"Appendix I parameter {key}={val!r}: expected a finite number")
        if d <= 0:
            raise ContourError(f"Appendix I parameter d={d!r}: expected d > 0")
        if b <= 0:
            raise ContourError(f"Appendix I parameter b={b!r}: expected b > 0 (b = 1 is simple)")
        if a - b <= 0:
            raise ContourError(f"Appendix I parameters a={a!r}, b={b!r}: expected a > b")
        if c < 0:
            raise ContourError(f"Appendix I parameter c={c!r}: expected c ≥ 0")
        if int(K) < 3:
            raise ContourError(f"Appendix I parameter K={K!r}: expected at least 3 points")
        theta = np.linspace(0.0, 2.0 * np.pi, int(K), endpoint=False)
        k = (a - b) / b
        re = d * ((a - b) * np.cos(theta) + c * np.cos(k * theta))
        im = d * ((a - b) * np.sin(theta) - c * np.sin(k * theta))
        z = (re + 1j * im) * np.exp(1j * rotation_rad) + center
        return cls(z, name=name or f"appendix_i(a={a}, b={b}, c={c}, d={d})")

    @classmethod
    def from_points(
        cls, points: npt.ArrayLike, *, name: str = "points", max_segment_m: float | None = None
    ) -> Contour:
        """From x/y metres (or complex); long edges are subdivided to ``max_segment_m`` if given,
        so the contour integrals see the edge and not only its two ends."""
        return cls(points, name=name, max_segment_m=max_segment_m)

    @classmethod
    def from_geojson(
        cls,
        obj: dict[str, Any],
        frame: LocalFrame | None = None,
        *,
        max_segment_m: float | None = None,
        name: str = "geojson",
    ) -> Contour:
        """From a parsed GeoJSON Polygon / Feature / FeatureCollection (the first polygon's outer
        ring, lon/lat) projected into ``frame`` (default: a frame at the ring's first point)."""
        lonlat = np.asarray(_first_ring(obj, name), dtype=float)
        if lonlat.ndim != 2 or lonlat.shape[1] < 2:
            raise ContourError(f"{name}: polygon ring must be a list of [lon, lat] positions")
        return cls.from_lonlat(lonlat[:, 0], lonlat[:, 1], frame, name=name,
                               max_segment_m=max_segment_m)

    @classmethod
    def from_lonlat(
        cls,
        lon_deg: npt.ArrayLike,
        lat_deg: npt.ArrayLike,
        frame: LocalFrame | None = None,
        *,
        max_segment_m: float | None = None,
        name: str = "lonlat",
    ) -> Contour:
        """From longitudes and latitudes, projected into ``frame`` (default: a frame at the first
        point)."""
        lon, lat = np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float)
        if lon.shape != lat.shape or lon.ndim != 1 or lon.size == 0:
            raise ContourError(f"{name}: expected equally long lists of longitudes and latitudes")
        frame = frame or LocalFrame(float(lat[0]), float(lon[0]))
        return cls(frame.to_complex(lat, lon), name=name, max_segment_m=max_segment_m)

    # --- geometry -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.z.size)

    def __repr__(self) -> str:
        return f"Contour({self.name!r}, K={len(self)}, length={self.length:.1f} m, area={self.area:.1f} m²)"

    @cached_property
    def dz_abs(self) -> np.ndarray:
        """|dz| = |z_k − z_{k−1}| (docs/theory.md §3), one per point."""
        return np.abs(self.z - np.roll(self.z, 1))

    @cached_property
    def weights(self) -> np.ndarray:
        """Trapezoidal arc weights w_k for ∮ f |dz| ≈ Σ f(z_k) w_k; they sum to l(γ)."""
        return 0.5 * (self.dz_abs + np.roll(self.dz_abs, -1))

    @cached_property
    def length(self) -> float:
        """l(γ) = ∮|dz| (3.2.1)."""
        return float(self.dz_abs.sum())

    @cached_property
    def centroid(self) -> complex:
        """z_c = ∮ z|dz| / l(γ) (3.2.1): the centre of mass of the contour line, not of the area."""
        return complex(np.sum(self.z * self.weights) / self.length)

    @cached_property
    def area(self) -> float:
        return float(self._poly.area)

    @cached_property
    def diameter(self) -> float:
        x0, y0, x1, y1 = self._poly.bounds
        return float(math.hypot(x1 - x0, y1 - y0))

    @cached_property
    def mean_segment_m(self) -> float:
        return self.length / len(self)

    @cached_property
    def r_c(self) -> float:
        """Radius of the largest circle about z_c inside γ (§4.2.1, Fig 4.1b); 0 if z_c is outside."""
        zc = self.centroid
        if not self.winding_number(np.array([zc]))[0]:
            return 0.0
        return float(self.distance_to_boundary(np.array([zc]))[0])

    @cached_property
    def inscribed_circle(self) -> tuple[complex, float]:
        """Largest inscribed circle anywhere (pole of inaccessibility): (centre, radius)."""
        line = shapely.maximum_inscribed_circle(self._poly, tolerance=self.diameter * 1e-5)
        (cx, cy), (bx, by) = np.asarray(line.coords)
        return complex(cx, cy), float(math.hypot(bx - cx, by - cy))

    @cached_property
    def centroid_well_inside(self) -> bool:
        """z_c is inside γ with r_c at least half the largest inscribed radius: the thesis' z_c-based
        constructions (stage-1 circle, attraction toward z_c) hold (docs/theory.md §5)."""
        return self.r_c >= 0.5 * self.inscribed_circle[1] and self.r_c > 0

    @cached_property
    def stage1_circle(self) -> tuple[complex, float]:
        """The stage-1 circle (§4.2): (z_c, r_c) as in the thesis while z_c sits well inside; else the
        largest inscribed circle, which is what the thesis picked by hand for such areas (§4.5.3)."""
        if self.centroid_well_inside:
            return self.centroid, self.r_c
        return self.inscribed_circle

    def nearest_points(self, z: npt.ArrayLike) -> np.ndarray:
        """The point of the contour line nearest to each of ``z`` (complex, one per point)."""
        zz = np.asarray(z, dtype=np.complex128).ravel()
        line = self._poly.exterior
        at = shapely.line_locate_point(line, shapely.points(zz.real, zz.imag))
        xy = shapely.get_coordinates(shapely.line_interpolate_point(line, at))
        return xy[:, 0] + 1j * xy[:, 1]

    def winding_number(self, z: npt.ArrayLike) -> np.ndarray:
        """n(γ, z) (2.3.13) for N points at once: 1 inside, 0 outside, as int8.

        Points on the boundary or within ``BOUNDARY_TOL_REL × diameter`` of it count as inside, so
        the answer never flips with round-off and is never NaN.
        """
        zz = np.asarray(z, dtype=np.complex128).ravel()
        out = np.zeros(zz.shape, dtype=np.int8)
        ok = np.isfinite(zz)
        if ok.any():
            out[ok] = shapely.intersects_xy(self._within_tol, zz[ok].real, zz[ok].imag)
        return out

    @cached_property
    def _within_tol(self) -> shapely.Polygon:
        """γ grown by the boundary tolerance and prepared: one point-in-polygon test per point
        (6× faster than a distance test at N = 200, K = 1000; same answers)."""
        grown = self._poly.buffer(BOUNDARY_TOL_REL * self.diameter)
        shapely.prepare(grown)
        return grown

    def distance_to_boundary(self, z: npt.ArrayLike) -> np.ndarray:
        """Euclidean distance from each point to the contour line (≥ 0, inside or outside)."""
        zz = np.asarray(z, dtype=np.complex128).ravel()
        return np.asarray(
            shapely.distance(self._poly.exterior, shapely.points(zz.real, zz.imag)), dtype=float
        )

    def inset(self, margin_m: float) -> Contour:
        """The area shrunk by ``margin_m`` on every side (a negative GEOS buffer), sampled like this
        one. A unit circling its reference point on a radius r lands inside γ if its reference stays
        inside ``inset(r)``."""
        if not (math.isfinite(margin_m) and margin_m >= 0):
            raise ContourError(
                f"{self.name}: inset margin_m={margin_m!r}: expected a finite number ≥ 0"
            )
        if margin_m == 0:
            return self
        shrunk = self._poly.buffer(-margin_m)
        if shrunk.is_empty or shrunk.geom_type != "Polygon":
            raise ContourError(
                f"{self.name}: nothing (or several pieces) left after an inset of {margin_m} m"
            )
        ring = np.asarray(shrunk.exterior.coords)
        return Contour(
            ring[:, 0] + 1j * ring[:, 1],
            name=f"{self.name} inset {margin_m:g} m",
            max_segment_m=self.mean_segment_m,
        )

    def as_xy(self) -> np.ndarray:
        """(K, 2) x/y metres, for plotting and files."""
        return np.c_[self.z.real, self.z.imag]


def _subdivide(z: np.ndarray, max_segment_m: float) -> np.ndarray:
    if not (max_segment_m > 0):
        raise ContourError(f"max_segment_m={max_segment_m!r}: expected > 0")
    nxt = np.roll(z, -1)
    pieces = np.maximum(1, np.ceil(np.abs(nxt - z) / max_segment_m).astype(int))
    out = [z[k] + (nxt[k] - z[k]) * np.arange(n) / n for k, n in enumerate(pieces)]
    return np.concatenate(out)


def _first_ring(obj: Any, label: str) -> list[Any]:
    if not isinstance(obj, dict):
        raise ContourError(f"{label}: GeoJSON must be an object")
    kind = obj.get("type")
    if kind == "FeatureCollection":
        for feat in obj.get("features") or []:
            try:
                return _first_ring(feat, label)
            except ContourError:
                continue
        raise ContourError(f"{label}: FeatureCollection holds no Polygon")
    if kind == "Feature":
        return _first_ring(obj.get("geometry"), label)
    if kind == "Polygon":
        coords = obj.get("coordinates")
        if not coords:
            raise ContourError(f"{label}: Polygon has no coordinates")
        return coords[0]
    if kind == "MultiPolygon":
        coords = obj.get("coordinates")
        if not coords or not coords[0]:
            raise ContourError(f"{label}: MultiPolygon has no coordinates")
        return coords[0][0]
    raise ContourError(f"{label}: expected a GeoJSON Polygon, got type {kind!r}")
