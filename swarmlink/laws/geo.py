"""WGS-84 latitude/longitude/altitude <-> local East-North-Up metres about a scenario origin.

The laws work in a flat local frame (x east, y north, metres; z = x + iy in the thesis' complex
notation). The geodesy is pymap3d's geodetic2ecef on WGS-84, its formula line for line; we only keep
the origin's half of geodetic2enu and invert it by Newton's method, because pymap3d's per-call cost
was a fifth of fast mode's run time (agents and SITLs convert every control tick). For that reason
one point takes the formula in math floats, with no numpy call per step, and the prime-vertical
radius divides by a square root where pymap3d calls hypot: a scalar np.hypot cost half of a point's
2.8 µs, math.hypot rounds differently from the array path's, and a square root is the same in both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
import pymap3d

from swarmlink.errors import ParameterError

ArrayLike = npt.ArrayLike
WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
#: Newton steps of LocalFrame.to_geodetic (each shrinks the error ~distance/Earth radius: 600× at
#: 10 km); a point still off by more than NEWTON_TOL_M (near a pole, say) goes to pymap3d's inverse
NEWTON_STEPS = 3
NEWTON_TOL_M = 1e-6
#: points LocalFrame.points_to_complex keeps; beyond, it starts afresh (about a minute of a
#: 100-unit swarm's reports)
POINT_MEMO_MAX = 65_536
#: from this many new points points_to_complex converts them in one numpy call, below in floats
POINT_BATCH_MIN = 8


def _geodetic2ecef_point(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """pymap3d.geodetic2ecef (WGS-84) for one point in floats: :func:`_geodetic2ecef`'s value
    bit for bit (tested)."""
    a, b = WGS84.semimajor_axis, WGS84.semiminor_axis
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    ac, bs = a * math.cos(lat), b * math.sin(lat)
    n = a**2 / math.sqrt(ac * ac + bs * bs)  # prime-vertical radius
    return (
        (n + alt_m) * math.cos(lat) * math.cos(lon),
        (n + alt_m) * math.cos(lat) * math.sin(lon),
        (n * (b / a) ** 2 + alt_m) * math.sin(lat),
    )


def _geodetic2ecef(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray) -> tuple:
    """pymap3d.geodetic2ecef (WGS-84) on arrays, the prime-vertical radius as the point path
    has it."""
    a, b = WGS84.semimajor_axis, WGS84.semiminor_axis
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    ac, bs = a * np.cos(lat), b * np.sin(lat)
    n = a**2 / np.sqrt(ac * ac + bs * bs)
    return (
        (n + alt_m) * np.cos(lat) * np.cos(lon),
        (n + alt_m) * np.cos(lat) * np.sin(lon),
        (n * (b / a) ** 2 + alt_m) * np.sin(lat),
    )


@dataclass(frozen=True)
class LocalFrame:
    """An ENU tangent plane at ``(lat0_deg, lon0_deg, alt0_m)``; the scenario origin."""

    lat0_deg: float
    lon0_deg: float
    alt0_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat0_deg) and -90.0 <= self.lat0_deg <= 90.0):
            raise ParameterError(f"origin lat0_deg={self.lat0_deg!r}: expected -90..90 degrees")
        if not (math.isfinite(self.lon0_deg) and -180.0 <= self.lon0_deg <= 180.0):
            raise ParameterError(f"origin lon0_deg={self.lon0_deg!r}: expected -180..180 degrees")
        if not math.isfinite(self.alt0_m):
            raise ParameterError(f"origin alt0_m={self.alt0_m!r}: expected a finite number")

    @cached_property
    def _ecef0(self) -> tuple[tuple[float, float, float], list[list[float]]]:
        """The origin in ECEF and the ECEF → ENU rotation (rows east, north, up)."""
        x0, y0, z0 = pymap3d.geodetic2ecef(self.lat0_deg, self.lon0_deg, self.alt0_m, ell=WGS84)
        la, lo = math.radians(self.lat0_deg), math.radians(self.lon0_deg)
        rot = np.array([
            [-math.sin(lo), math.cos(lo), 0.0],
            [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)],
            [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)],
        ])  # fmt: skip
        return (float(x0), float(y0), float(z0)), rot.tolist()

    @cached_property
    def _m_per_unit(self) -> tuple[float, float, float]:
        """d(east, north, up)/d(lon°, lat°, alt m) at the origin: the Newton step of to_geodetic."""
        h = 1e-4
        e, n, u = self.to_local(
            self.lat0_deg + np.array([0.0, h, 0.0]), self.lon0_deg + np.array([h, 0.0, 0.0]),
            self.alt0_m + np.array([0.0, 0.0, 1.0]),
        )
        return float(e[0] / h), float(n[1] / h), float(u[2])

    def to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic -> (east_m, north_m, up_m) about the origin.

        pymap3d's geodetic2ecef (:func:`_geodetic2ecef`), then the origin's fixed rotation: what
        pymap3d.geodetic2enu computes, without redoing the origin's half on every call. One point
        (what every control tick converts) takes the formula in ``math`` floats: numpy's per-call
        cost was most of the 5.7 µs.
        """
        if isinstance(lat_deg, float) and isinstance(lon_deg, float) and isinstance(alt_m, float | int):
            x, y, z = _geodetic2ecef_point(lat_deg, lon_deg, float(alt_m))
        else:
            x, y, z = _geodetic2ecef(
                np.asarray(lat_deg, float), np.asarray(lon_deg, float), np.asarray(alt_m, float)
            )
        e, n, u = self._rotate(x, y, z)
        return np.asarray(e, float), np.asarray(n, float), np.asarray(u, float)

    def _rotate(self, x: ArrayLike, y: ArrayLike, z: ArrayLike) -> tuple:
        """ECEF -> ENU about the origin (floats stay floats, arrays stay arrays)."""
        (x0, y0, z0), r = self._ecef0
        dx, dy, dz = x - x0, y - y0, z - z0
        return (
            r[0][0] * dx + r[0][1] * dy,
            r[1][0] * dx + r[1][1] * dy + r[1][2] * dz,
            r[2][0] * dx + r[2][1] * dy + r[2][2] * dz,
        )

    def point_to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple:
        """:meth:`to_local` of one point, floats in and out: to_geodetic's Newton steps."""
        return self._rotate(*_geodetic2ecef_point(lat_deg, lon_deg, alt_m))

    def to_geodetic(
        self, east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(east_m, north_m, up_m) about the origin -> (lat_deg, lon_deg, alt_m).

        Newton's method on :meth:`to_local` with the origin's Jacobian: each step shrinks the error
        by about distance / Earth radius, so three steps reach 1 µm within 10 km, for one point in
        a tenth of pymap3d.enu2geodetic's time. Points still more than
        ``NEWTON_TOL_M`` off (far away, near a pole), or out of range (across a pole or the
        antimeridian), are handed to pymap3d.enu2geodetic.
        """
        target = np.broadcast_arrays(
            np.asarray(east_m, float), np.asarray(north_m, float), np.asarray(up_m, float)
        )
        if target[0].ndim == 0:
            one = self.point_to_geodetic(*(float(v) for v in target))
            return np.array(one[0]), np.array(one[1]), np.array(one[2])
        te, tn, tu = target
        je, jn, ju = self._m_per_unit
        lon, lat, alt = self.lon0_deg + te / je, self.lat0_deg + tn / jn, self.alt0_m + tu / ju
        for _ in range(NEWTON_STEPS):
            e, n, u = self.to_local(lat, lon, alt)
            lon, lat, alt = lon + (te - e) / je, lat + (tn - n) / jn, alt + (tu - u) / ju
        e, n, u = self.to_local(lat, lon, alt)
        off = np.maximum(np.maximum(abs(te - e), abs(tn - n)), abs(tu - u)) > NEWTON_TOL_M
        off |= (abs(lat) > 90.0) | (abs(lon) > 180.0)  # across a pole or the antimeridian
        if np.any(off):
            exact = pymap3d.enu2geodetic(
                te[off], tn[off], tu[off], self.lat0_deg, self.lon0_deg, self.alt0_m, ell=WGS84
            )
            for v, x in zip((lat, lon, alt), exact, strict=True):
                v[off] = x
        return lat, lon, alt

    def point_to_geodetic(
        self, east_m: float, north_m: float, up_m: float
    ) -> tuple[float, float, float]:
        """:meth:`to_geodetic` of one point, floats in and out: the same Newton steps on
        :meth:`point_to_local`, with no numpy call (an agent converts its reference every tick)."""
        je, jn, ju = self._m_per_unit
        lon, lat = self.lon0_deg + east_m / je, self.lat0_deg + north_m / jn
        alt = self.alt0_m + up_m / ju
        for _ in range(NEWTON_STEPS):
            e, n, u = self.point_to_local(lat, lon, alt)
            lon, lat, alt = lon + (east_m - e) / je, lat + (north_m - n) / jn, alt + (up_m - u) / ju
        e, n, u = self.point_to_local(lat, lon, alt)
        off = not max(abs(east_m - e), abs(north_m - n), abs(up_m - u)) <= NEWTON_TOL_M
        if off or abs(lat) > 90.0 or abs(lon) > 180.0:  # far, near a pole, across the antimeridian
            exact = pymap3d.enu2geodetic(
                east_m, north_m, up_m, self.lat0_deg, self.lon0_deg, self.alt0_m, ell=WGS84
            )
            return float(exact[0]), float(exact[1]), float(exact[2])
        return lat, lon, alt

    def to_complex(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> np.ndarray:
        """Geodetic -> z = east + i·north, the laws' position type."""
        e, n, _ = self.to_local(lat_deg, lon_deg, self.alt0_m)
        return e + 1j * n

    @cached_property
    def _point_memo(self) -> dict[tuple[float, float], complex]:
        return {}

    def points_to_complex(self, lat_deg: list[float], lon_deg: list[float]) -> list[complex]:
        """:meth:`to_complex` of points that many callers convert alike (every agent reckons with
        the same peer reports each tick): each point is converted once per frame, the new ones
        in one numpy call, or in floats when they are few. numpy computes each element alone and
        the float path is the same formula with the same sin, cos and square root, so a point's
        value depends neither on the points beside it nor on the path (tested):
        :meth:`to_complex`'s, bit for bit. A list: an agent's row is a dozen points, in plain numbers."""
        memo = self._point_memo
        points = list(zip(lat_deg, lon_deg, strict=True))
        new = [p for p in points if p not in memo]
        if len(memo) + len(new) > POINT_MEMO_MAX:  # afresh: every point asked is new again
            memo.clear()
            new = list(dict.fromkeys(points))
        if len(new) < POINT_BATCH_MIN:  # one float point is the array's value, without numpy
            for p in new:
                e, n, _ = self.point_to_local(*p, self.alt0_m)
                memo[p] = complex(e, n)
        else:
            lat, lon = zip(*new, strict=True)
            z = self.to_complex(np.array(lat), np.array(lon)).tolist()
            memo.update(zip(new, z, strict=True))
        return [memo[p] for p in points]
