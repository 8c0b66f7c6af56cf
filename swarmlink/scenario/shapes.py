"""Where an area or obstacle comes from (Appendix I parameters, a GeoJSON or CSV file, x/y points)
and how it becomes a :class:`~swarmlink.laws.contour.Contour`: the files are read here, not in the
laws.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from swarmlink.errors import ContourError, ScenarioError
from swarmlink.laws.contour import Contour
from swarmlink.laws.geo import LocalFrame
from swarmlink.scenario.values import Table, show

SHAPE_SOURCES = ("shape", "geojson", "csv", "points")
APPENDIX_KEYS = ("a", "b", "c", "d", "K")

#: Contour points for a point-list area (GeoJSON, CSV, points): its edges are subdivided to
#: l(γ)/POLYGON_POINTS so the contour integrals see the edges, not only the corners; Appendix I's
#: default K (docs/theory.md §3).
POLYGON_POINTS = 1000


class ShapeKind(StrEnum):
    APPENDIX_I = "appendix_i"
    GEOJSON = "geojson"
    CSV = "csv"
    POINTS = "points"


@dataclass(frozen=True)
class ShapeSpec:
    """Where a contour comes from: Appendix I parameters, a GeoJSON or CSV file, or x/y points."""

    kind: ShapeKind
    a: float | None = None  # Appendix I (6.0.1): edges
    b: float = 1.0  # Appendix I: 1 for a simple contour
    c: float = 0.0  # Appendix I: smoothness (0 circle, 1 sharp)
    d: float | None = None  # Appendix I: size, m
    K: int = 1000  # Appendix I: contour points
    path: Path | None = None  # resolved absolute path for geojson/csv
    points: tuple[tuple[float, float], ...] = ()  # x/y metres
    center_m: tuple[float, float] = (0.0, 0.0)  # east, north offset (appendix_i and points)
    rotation_deg: float = 0.0  # counter-clockwise rotation (appendix_i only)
    _where: str = field(default="shape", repr=False, compare=False)  # "{source}: {key path}"

    def build(self, frame: LocalFrame, name: str = "area") -> Contour:
        """The contour in ``frame``'s local metres; a ContourError becomes a ScenarioError naming
        the key it came from. Point lists are subdivided to l(γ)/POLYGON_POINTS."""
        try:
            if self.kind == ShapeKind.APPENDIX_I:
                if self.a is None or self.d is None:
                    raise ContourError("Appendix I shape needs a and d")
                return Contour.appendix_i(
                    self.a, self.b, self.c, self.d, self.K,  # type: ignore[arg-type]
                    center=complex(*self.center_m), rotation_rad=math.radians(self.rotation_deg),
                    name=name,
                )  # fmt: skip
            if self.kind == ShapeKind.POINTS:
                raw = Contour.from_points(np.asarray(self.points) + self.center_m, name=name)
            else:
                assert self.path is not None
                read = read_geojson if self.kind == ShapeKind.GEOJSON else read_csv
                raw = read(self.path, frame, name)
            return Contour.from_points(raw.z, name=name, max_segment_m=raw.length / POLYGON_POINTS)
        except ContourError as err:
            raise ScenarioError(f"{self._where}: {err}") from err
        except (ValueError, TypeError) as err:  # malformed coordinates in a user's file
            raise ScenarioError(
                f"{self._where}: {name}: coordinates are not numbers ({err})"
            ) from err


def read_geojson(path: Path, frame: LocalFrame | None, name: str) -> Contour:
    """The first polygon of a GeoJSON file (lon/lat) in ``frame``."""
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ContourError(f"{path}: cannot read GeoJSON ({err})") from err
    return Contour.from_geojson(obj, frame, name=name)


def read_csv(path: Path, frame: LocalFrame | None, name: str) -> Contour:
    """A CSV with a header: columns ``x,y`` (metres) or ``lon,lat`` (degrees, in ``frame``)."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ContourError(f"{path}: cannot read CSV ({err})") from err
    if not rows:
        raise ContourError(f"{path}: no rows")
    cols = {c.strip().lower(): c for c in rows[0] if c is not None}
    try:
        if "x" in cols and "y" in cols:
            xy = [(float(r[cols["x"]]), float(r[cols["y"]])) for r in rows]
            return Contour.from_points(xy, name=name)
        if "lon" in cols and "lat" in cols:
            lon = [float(r[cols["lon"]]) for r in rows]
            lat = [float(r[cols["lat"]]) for r in rows]
            return Contour.from_lonlat(lon, lat, frame, name=name)
    except (TypeError, ValueError) as err:
        if isinstance(err, ContourError):
            raise
        raise ContourError(f"{path}: a coordinate is not a number ({err})") from err
    raise ContourError(f"{path}: expected columns x,y or lon,lat, got {list(rows[0])}")


def read_shape(t: Table, base: Path) -> ShapeSpec:
    """A shape source (exactly one of SHAPE_SOURCES) and its placement, from an area or obstacle
table; a file is looked for relative to ``base``."""
    given = [k for k in SHAPE_SOURCES if t.has(k)]
    if len(given) != 1:
        what = (
            "no shape source" if not given else f"{len(given)} shape sources ({', '.join(given)})"
        )
        raise ScenarioError(
            f"{t.source}: {t.path}: {what}; give exactly one of {', '.join(SHAPE_SOURCES)}"
        )
    kind = given[0]
    where = f"{t.source}: {t.where(kind)}"
    if kind in ("geojson", "csv") and t.has("center_m"):
        raise t.error(
            "center_m",
            f"applies to shape and points only, not {kind} (a file is placed "
            "by its own coordinates)",
        )
    if kind != "shape" and t.has("rotation_deg"):
        raise t.error("rotation_deg", f"applies to shape (Appendix I) only, not {kind}")
    center = t.pair("center_m", (0.0, 0.0))
    if kind == "shape":
        s = t.table("shape", APPENDIX_KEYS)
        return ShapeSpec(
            ShapeKind.APPENDIX_I,
            a=s.number("a"),
            b=s.number("b", 1.0),
            c=s.number("c", 0.0),
            d=s.number("d"),
            K=s.integer("K", 1000, ge=3),
            center_m=center,
            rotation_deg=t.number("rotation_deg", 0.0),
            _where=where,
        )
    if kind == "points":
        value = t.raw("points")
        if not (isinstance(value, list) and len(value) >= 3):
            raise t.error(
                "points", f"expected an array of at least 3 [x, y] metres, got {show(value)}"
            )
        pts = []
        for j, p in enumerate(value):
            if not (isinstance(p, list) and len(p) == 2):
                raise t.error(f"points[{j}]", f"expected [x, y] metres, got {show(p)}")
            pts.append(
                tuple(t.check_number(f"{t.where('points')}[{j}][{q}]", v) for q, v in enumerate(p))
            )
        return ShapeSpec(ShapeKind.POINTS, points=tuple(pts), center_m=center, _where=where)  # type: ignore[arg-type]
    rel = Path(t.string(kind)).expanduser()
    path = (rel if rel.is_absolute() else base / rel).resolve()
    if not path.is_file():
        raise t.error(kind, f"file not found: {path}")
    return ShapeSpec(ShapeKind(kind), path=path, _where=where)

