"""WGS-84 latitude/longitude/altitude <-> local East-North-Up metres about a scenario origin.

The laws work in a flat local frame (x east, y north, metres; z = x + iy in the thesis' complex
notation). Geodesy is pymap3d's, not ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pymap3d

from .errors import ParameterError

ArrayLike = npt.ArrayLike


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

    def to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic -> (east_m, north_m, up_m) about the origin."""
        e, n, u = pymap3d.geodetic2enu(
            np.asarray(lat_deg, float),
            np.asarray(lon_deg, float),
            np.asarray(alt_m, float),
            self.lat0_deg,
            self.lon0_deg,
            self.alt0_m,
        )
        return np.asarray(e, float), np.asarray(n, float), np.asarray(u, float)

    def to_geodetic(
        self, east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(east_m, north_m, up_m) about the origin -> (lat_deg, lon_deg, alt_m)."""
        lat, lon, alt = pymap3d.enu2geodetic(
            np.asarray(east_m, float),
            np.asarray(north_m, float),
            np.asarray(up_m, float),
            self.lat0_deg,
            self.lon0_deg,
            self.alt0_m,
        )
        return np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)

    def to_complex(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> np.ndarray:
        """Geodetic -> z = east + i·north, the laws' position type."""
        e, n, _ = self.to_local(lat_deg, lon_deg, self.alt0_m)
        return e + 1j * n
