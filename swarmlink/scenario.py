"""The scenario file (TOML): one schema, read once into frozen dataclasses, with precise errors.

Every error is a :class:`~swarmlink.errors.ScenarioError` whose message starts with
``{source}: {key path}: `` and says what was expected (``field.toml: areas[0].units: expected an
integer ≥ 1, got -3``). Unknown keys are errors that list the allowed keys and suggest the closest.
Types are strict: a bool is not a number; an int is fine where a float is expected.

:func:`load` checks the schema and the relations between keys; the geometry (a self-intersecting
shape, an unreadable GeoJSON) is checked when contours are built, which :func:`check` does for
every area and obstacle. The embedded default is ``swarmlink/data/default_scenario.toml``.
"""

from __future__ import annotations

import difflib
import importlib.util
import math
import re
import tomllib
from dataclasses import dataclass, field, fields, is_dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmlink.errors import ContourError, ParameterError, ScenarioError
from swarmlink.laws.analysis import suggest_params, thesis_damping
from swarmlink.laws.channel import ChannelParams
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area, FormationParams
from swarmlink.laws.geo import LocalFrame

MODES = ("fast", "sitl")
RELEASE_PATTERNS = ("line", "ring", "grid")
CONTROLLER_OUTPUTS = ("velocity", "attitude", "position")
TRACK_FORMATS = ("csv", "parquet")
PARQUET_MODULES = ("pandas", "pyarrow")  # what tracks = "parquet" writes with (extra [parquet])
SHAPE_SOURCES = ("shape", "geojson", "csv", "points")
APPENDIX_KEYS = ("a", "b", "c", "d", "K")
WEIGHT_KEYS = ("k_A1", "k_A2", "k_R2", "k_M", "k_F", "k_AC", "k_O")
REQUIRED_WEIGHTS = ("k_A1", "k_A2", "k_R2", "k_M")  # k_F defaults to thesis_damping, k_AC, k_O to 0

#: Contour points for a point-list area (GeoJSON, CSV, points): its edges are subdivided to
#: l(γ)/POLYGON_POINTS so the contour integrals see the edges, not only the corners; Appendix I's
#: default K (SPEC §1).
POLYGON_POINTS = 1000
#: Reference-point speed limit as a fraction of the glider's airspeed when not given (our choice:
#: leaves the autopilot 20 % of airspeed to correct cross-track error).
REF_SPEED_FRACTION = 0.8
DEFAULT_SOURCE = "<default>"

_REQUIRED: Any = object()  # sentinel: the key has no default


# --- the schema's value types ------------------------------------------------------------------
@dataclass(frozen=True)
class ShapeSpec:
    """Where a contour comes from: Appendix I parameters, a GeoJSON or CSV file, or x/y points."""

    kind: str  # "appendix_i" | "geojson" | "csv" | "points"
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
        the key it came from."""
        try:
            if self.kind == "appendix_i":
                if self.a is None or self.d is None:
                    raise ContourError("Appendix I shape needs a and d")
                return Contour.appendix_i(
                    self.a,  # type: ignore[arg-type]  # any a > b is a closed curve
                    self.b,
                    self.c,
                    self.d,
                    self.K,
                    center=complex(*self.center_m),
                    rotation_rad=math.radians(self.rotation_deg),
                    name=name,
                )
            if self.kind == "geojson":
                assert self.path is not None
                raw = Contour.from_geojson(self.path, frame, name=name)
            elif self.kind == "csv":
                assert self.path is not None
                raw = Contour.from_csv(self.path, frame)
            elif self.kind == "points":
                raw = Contour.from_points(np.asarray(self.points) + self.center_m, name=name)
            else:
                raise ContourError(f"unknown shape kind {self.kind!r}")
            return Contour.from_points(raw.z, name=name, max_segment_m=raw.length / POLYGON_POINTS)
        except ContourError as err:
            raise ScenarioError(f"{self._where}: {err}") from err
        except (ValueError, TypeError) as err:  # malformed coordinates in a user's file
            raise ScenarioError(
                f"{self._where}: {name}: coordinates are not numbers ({err})"
            ) from err


@dataclass(frozen=True)
class AreaSpec:
    name: str
    units: int
    shape: ShapeSpec
    weights: dict[str, float] | None  # None means "auto" (analysis.suggest_params)


@dataclass(frozen=True)
class UnitsSpec:
    release: str  # "line" | "ring" | "grid"
    release_center_m: tuple[float, float]  # east, north of the pattern's centre
    release_spacing_m: float
    release_heading_deg: float  # compass: 0 north, 90 east
    alt_m: float  # release altitude above the origin's ground
    aircraft: str  # JSBSim model name
    airspeed_m_s: float


@dataclass(frozen=True)
class ControllerSpec:
    output: str  # "velocity" | "attitude" | "position"
    rate_hz: float
    mass_kg: float  # reference-point mass m in m z̈ = u
    ref_speed_max_m_s: float
    d_0_m: float  # operational diameter (4.4.1)
    d_c_m: float  # sensing/communication range for F_M (4.4.8); inf for none
    peer_age_limit_s: float
    own_stale_s: float
    failsafe_s: float
    freeze_alt_m: float | None  # None: no freeze stage (§4.4.2)
    switch_quorum: float
    guard_m: float  # reference points keep this far inside an area: the vehicle circles them


#: The swarm's RF channel (:mod:`swarmlink.swarm` says why): R_0 at 10 cm with a CC2591-class range
#: extender and 3 dBi antennas, dBm; the CIR threshold before despreading (the CC2420 spreads 4 bits
#: over 32 chips, 9 dB processing gain, so 0.01 on air is about the thesis' γ_t = 0.1 after it).
SWARM_R0_DBM = -5.0
SWARM_GAMMA_T = 0.01
MESH_LAWS = ("all_to_all", "fixed")  # the swarm network is a mesh of peers (§5.1)


@dataclass(frozen=True)
class RadioSpec:
    law: str  # mesh power-control law, one of MESH_LAWS
    R_t_dbm: float  # target received power (SPEC §6)
    packet_loss: float
    range_m: float
    medium: dict[str, float]  # ChannelParams overrides, checked on load

    def channel_params(self) -> ChannelParams:
        """The swarm channel with ``medium``'s overrides (validated by :func:`_cross_check`)."""
        base = ChannelParams(r0_dbm=SWARM_R0_DBM, gamma_t=SWARM_GAMMA_T)
        return replace(base, **self.medium)  # type: ignore[arg-type]


@dataclass(frozen=True)
class OutputsSpec:
    tracks: str  # "csv" | "parquet"
    tlog: bool
    can_log: bool
    plot: bool


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario: every default filled in, every path absolute."""

    name: str
    seed: int
    mode: str  # "fast" | "sitl"
    speedup: float
    time_limit_s: float
    origin: LocalFrame
    areas: tuple[AreaSpec, ...]
    obstacles: tuple[ShapeSpec, ...]
    units: UnitsSpec
    controller: ControllerSpec
    radio: RadioSpec
    outputs: OutputsSpec
    source: str  # file path, or "<default>"

    @property
    def n_units(self) -> int:
        return sum(area.units for area in self.areas)

    def assignment(self) -> np.ndarray:
        """(N,) area index per unit: the first area's units first."""
        return np.repeat(np.arange(len(self.areas)), [area.units for area in self.areas])

    def contours(self) -> list[Contour]:
        return [area.shape.build(self.origin, area.name) for area in self.areas]

    def obstacle_contours(self) -> list[Contour]:
        return [shape.build(self.origin, f"obstacle{i}") for i, shape in enumerate(self.obstacles)]

    def formation_areas(self) -> list[Area]:
        """Each area's contour and controller: ``auto`` weights from analysis.suggest_params, given
        weights with k_F = thesis_damping (§4.5) unless set; d_0, d_c from the controller."""
        ctl = self.controller
        out = []
        for i, (area, contour) in enumerate(zip(self.areas, self.contours(), strict=True)):
            try:
                if area.weights is None:
                    params = suggest_params(
                        contour, area.units, m=ctl.mass_kg, d_0=ctl.d_0_m
                    ).params
                else:
                    w = area.weights
                    k_F = w.get("k_F")
                    params = FormationParams(
                        k_A1=w["k_A1"],
                        k_A2=w["k_A2"],
                        k_R2=w["k_R2"],
                        k_M=w["k_M"],
                        k_F=(
                            thesis_damping(ctl.mass_kg, w["k_A1"], contour.length)
                            if k_F is None
                            else k_F
                        ),
                        m=ctl.mass_kg,
                        k_AC=w.get("k_AC", 0.0),
                        k_O=w.get("k_O", 0.0),
                    )
                params = params.with_(d_0=ctl.d_0_m, d_c=ctl.d_c_m)
            except ParameterError as err:
                raise ScenarioError(f"{self.source}: areas[{i}].weights: {err}") from err
            out.append(Area(contour, params))
        return out

    def release_positions(self) -> np.ndarray:
        """Complex (N,) east + i·north, metres, of each unit at release; deterministic.

        line: abreast, perpendicular to the heading, unit 0 on the left looking along the heading;
        ring: circumference N·spacing, unit 0 due north of the centre, then clockwise; grid:
        ceil(√N) columns, rows perpendicular to the heading, the first row leading, a short last
        row filled from the left.
        """
        u = self.units
        n = self.n_units
        k = np.arange(n)
        centre = complex(*u.release_center_m)
        s = u.release_spacing_m
        if u.release == "ring":
            theta = 2.0 * np.pi * k / n  # compass angle about the centre
            return centre + n * s / (2.0 * np.pi) * (np.sin(theta) + 1j * np.cos(theta))
        h = math.radians(u.release_heading_deg)
        fwd = complex(math.sin(h), math.cos(h))  # along the heading, east + i·north
        right = fwd * -1j
        if u.release == "line":
            return centre + right * s * (k - (n - 1) / 2.0)
        cols = math.isqrt(n - 1) + 1  # ceil(√N)
        rows = -(-n // cols)
        row, col = np.divmod(k, cols)
        return centre + s * ((col - (cols - 1) / 2.0) * right + ((rows - 1) / 2.0 - row) * fwd)

    def release_headings_deg(self) -> np.ndarray:
        """(N,) compass heading at release: line/grid the pattern's heading; ring towards the centre."""
        n = self.n_units
        if self.units.release == "ring":
            return (360.0 * np.arange(n) / n + 180.0) % 360.0
        return np.full(n, self.units.release_heading_deg % 360.0)

    def with_overrides(
        self,
        *,
        seed: int | None = None,
        mode: str | None = None,
        units: int | None = None,
        speedup: float | None = None,
    ) -> Scenario:
        """The same scenario with command-line overrides, validated like the file's keys.

        ``units``: a new total N split over the areas in proportion to their counts (largest
        remainder, ties to the earlier area), every area keeping at least one unit.
        """
        given = {"seed": seed, "mode": mode, "speedup": speedup}
        t = _Table(
            self.source, "scenario", {k: v for k, v in given.items() if v is not None}, tuple(given)
        )
        changes: dict[str, Any] = {}
        if seed is not None:
            changes["seed"] = t.integer("seed", ge=0)
        if mode is not None:
            changes["mode"] = t.string("mode", choices=MODES)
        if speedup is not None:
            changes["speedup"] = t.number("speedup", gt=0)
        if units is not None:
            n_areas = len(self.areas)
            u = _Table(self.source, "", {"units (override)": units}, ("units (override)",))
            total = u.integer("units (override)", ge=n_areas)
            counts = _split_units(total, [area.units for area in self.areas])
            changes["areas"] = tuple(
                replace(area, units=n) for area, n in zip(self.areas, counts, strict=True)
            )
        out = replace(self, **changes)
        _cross_check(out)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-able resolved scenario: every field in declaration order, inf as "inf", paths as
        strings, origin as {lat_deg, lon_deg, alt_m}, weights None as "auto"."""
        out = _jsonable(self)
        assert isinstance(out, dict)
        return out


# --- public functions ---------------------------------------------------------------------------
def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file; relative shape paths are relative to its folder."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read scenario file ({err.strerror or err})") from err
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from err
    return loads(text, source=str(path), base_dir=p.resolve().parent)


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> Scenario:
    """Validate TOML text; ``base_dir`` (default: the working directory) resolves shape paths."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
        if m:
            msg = f"line {m[1]}, column {m[2]}: invalid TOML: {msg[: m.start()]}"
        else:
            msg = f"invalid TOML: {msg}"
        raise ScenarioError(f"{source}: {msg}") from err
    base = Path.cwd() if base_dir is None else Path(base_dir)
    top = _Table(source, "", raw, _TOP_KEYS)
    scn = top.table("scenario", _SCENARIO_KEYS, required=False)
    origin = top.table("origin", ("lat_deg", "lon_deg", "alt_m"))
    units_t = top.table("units", _UNITS_KEYS, required=False)
    ctl = top.table("controller", _CONTROLLER_KEYS, required=False)
    radio = top.table(
        "radio", ("law", "R_t_dbm", "packet_loss", "range_m", "medium"), required=False
    )
    outputs = top.table("outputs", ("tracks", "tlog", "can_log", "plot"), required=False)

    area_tables = top.array_of_tables("areas", _AREA_KEYS, required=True)
    areas = tuple(_area(t, i, base) for i, t in enumerate(area_tables))
    obstacles = tuple(
        _shape(t, base) for t in top.array_of_tables("obstacles", _OBSTACLE_KEYS, required=False)
    )
    units = UnitsSpec(
        release=units_t.string("release", "line", choices=RELEASE_PATTERNS),
        release_center_m=units_t.pair("release_center_m", (-800.0, 0.0)),
        release_spacing_m=units_t.number("release_spacing_m", 60.0, gt=0),
        release_heading_deg=units_t.number("release_heading_deg", 90.0),
        alt_m=units_t.number("alt_m", 260.0, gt=0),
        aircraft=units_t.string("aircraft", "minisgs"),
        airspeed_m_s=units_t.number("airspeed_m_s", 12.0, gt=0),
    )
    controller = ControllerSpec(
        output=ctl.string("output", "position", choices=CONTROLLER_OUTPUTS),
        rate_hz=ctl.number("rate_hz", 10.0, gt=0),
        mass_kg=ctl.number("mass_kg", 100.0, gt=0),
        ref_speed_max_m_s=ctl.number(
            "ref_speed_max_m_s", round(REF_SPEED_FRACTION * units.airspeed_m_s, 9), gt=0
        ),
        d_0_m=ctl.number("d_0_m", 10.0, ge=0),
        d_c_m=ctl.number("d_c_m", math.inf, gt=0, allow_inf=True),
        peer_age_limit_s=ctl.number("peer_age_limit_s", 3.0, gt=0),
        own_stale_s=ctl.number("own_stale_s", 1.0, gt=0),
        failsafe_s=ctl.number("failsafe_s", 5.0, gt=0),
        freeze_alt_m=ctl.number("freeze_alt_m", None, gt=0),
        switch_quorum=ctl.number("switch_quorum", 0.75, gt=0, le=1),
        guard_m=ctl.number("guard_m", 35.0, ge=0),
    )
    scenario = Scenario(
        name=scn.string("name", "default"),
        seed=scn.integer("seed", 1, ge=0),
        mode=scn.string("mode", "fast", choices=MODES),
        speedup=scn.number("speedup", 3.0, gt=0),
        time_limit_s=scn.number("time_limit_s", 900.0, gt=0),
        origin=LocalFrame(
            origin.number("lat_deg", ge=-90, le=90),
            origin.number("lon_deg", ge=-180, le=180),
            origin.number("alt_m", 0.0),
        ),
        areas=areas,
        obstacles=obstacles,
        units=units,
        controller=controller,
        radio=RadioSpec(
            law=radio.string("law", "all_to_all"),
            R_t_dbm=radio.number("R_t_dbm", -70.0),
            packet_loss=radio.number("packet_loss", 0.0, ge=0, lt=1),
            range_m=radio.number("range_m", math.inf, gt=0, allow_inf=True),
            medium=radio.number_table("medium"),
        ),
        outputs=OutputsSpec(
            tracks=outputs.string("tracks", "csv", choices=TRACK_FORMATS),
            tlog=outputs.boolean("tlog", True),
            can_log=outputs.boolean("can_log", True),
            plot=outputs.boolean("plot", True),
        ),
        source=source,
    )
    _cross_check(scenario)
    return scenario


def default() -> Scenario:
    """The embedded default: 12 gliders released in a line into an Appendix-I area."""
    text = resources.files("swarmlink").joinpath("data/default_scenario.toml").read_text("utf-8")
    return loads(text, source=DEFAULT_SOURCE)


def check(path: str | Path | None) -> tuple[bool, str]:
    """Validate fully (schema, every contour, the formation areas): (True, summary) or
    (False, the error message). ``None`` checks the embedded default."""
    try:
        scn = default() if path is None else load(path)
        areas = scn.formation_areas()
        obstacles = scn.obstacle_contours()
    except ScenarioError as err:
        return False, str(err)
    return True, _summary(scn, areas, obstacles)


# --- reading tables -----------------------------------------------------------------------------
_TOP_KEYS = ("scenario", "origin", "areas", "obstacles", "units", "controller", "radio", "outputs")
_SCENARIO_KEYS = ("name", "seed", "mode", "speedup", "time_limit_s")
_PLACEMENT_KEYS = ("center_m", "rotation_deg")
_OBSTACLE_KEYS = SHAPE_SOURCES + _PLACEMENT_KEYS
_AREA_KEYS = ("name", "units", *SHAPE_SOURCES, *_PLACEMENT_KEYS, "weights")
_UNITS_KEYS = (
    "release", "release_center_m", "release_spacing_m", "release_heading_deg", "alt_m",
    "aircraft", "airspeed_m_s",
)  # fmt: skip
_CONTROLLER_KEYS = (
    "output", "rate_hz", "mass_kg", "ref_speed_max_m_s", "d_0_m", "d_c_m", "peer_age_limit_s",
    "own_stale_s", "failsafe_s", "freeze_alt_m", "switch_quorum", "guard_m",
)  # fmt: skip


def _show(value: Any) -> str:
    """A bad value as the user wrote it (TOML spelling for bools and inf)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _bounds(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    parts = [
        f"{op} {v:g}" for op, v in ((">", gt), ("≥", ge), ("<", lt), ("≤", le)) if v is not None
    ]
    return (" " + " and ".join(parts)) if parts else ""


class _Table:
    """One TOML table being read: unknown keys refused on entry, values read with strict types."""

    def __init__(self, source: str, path: str, data: Any, allowed: tuple[str, ...]):
        self.source, self.path, self.allowed = source, path, allowed
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: {path}: expected a table, got {_show(data)}")
        for key in data:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise self.error(key, f"unknown key; {hint}allowed: {', '.join(allowed)}")
        self.data: dict[str, Any] = data

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {self.where(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _REQUIRED) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _REQUIRED:
            raise self.error(key, "required key missing")
        return default

    def number(
        self,
        key: str,
        default: Any = _REQUIRED,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        allow_inf: bool = False,
    ) -> Any:
        if key not in self.data and default is not _REQUIRED:
            return default
        return self.check_number(self.where(key), self.raw(key), gt, ge, lt, le, allow_inf)

    def check_number(
        self,
        where: str,
        value: Any,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        allow_inf: bool = False,
    ) -> float:
        ok = _is_number(value) and not math.isnan(value)
        if ok and math.isinf(value):
            ok = allow_inf and value > 0
        if ok:
            ok = not (
                (gt is not None and value <= gt)
                or (ge is not None and value < ge)
                or (lt is not None and value >= lt)
                or (le is not None and value > le)
            )
        if not ok:
            kind = "a number" if allow_inf else "a finite number"
            extra = " (or inf)" if allow_inf else ""
            raise ScenarioError(
                f"{self.source}: {where}: expected {kind}{_bounds(gt, ge, lt, le)}{extra}, "
                f"got {_show(value)}"
            )
        return float(value)

    def integer(self, key: str, default: Any = _REQUIRED, *, ge: int | None = None) -> int:
        value = self.raw(key, default)
        if key not in self.data:
            return int(value)
        if not (isinstance(value, int) and not isinstance(value, bool)) or (
            ge is not None and value < ge
        ):
            raise self.error(
                key, f"expected an integer{_bounds(None, ge, None, None)}, got {_show(value)}"
            )
        return value

    def string(
        self, key: str, default: Any = _REQUIRED, *, choices: tuple[str, ...] | None = None
    ) -> str:
        value = self.raw(key, default)
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, choices, n=1) if isinstance(value, str) else []
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise self.error(key, f"expected one of {', '.join(choices)}, got {_show(value)}{hint}")
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"expected a non-empty string, got {_show(value)}")
        return value

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {_show(value)}")
        return value

    def pair(self, key: str, default: Any = _REQUIRED) -> tuple[float, float]:
        value = self.raw(key, default)
        if key not in self.data:
            return default
        if not (isinstance(value, list) and len(value) == 2):
            raise self.error(key, f"expected [east, north] metres, got {_show(value)}")
        x, y = (self.check_number(f"{self.where(key)}[{j}]", v) for j, v in enumerate(value))
        return (x, y)

    def table(self, key: str, allowed: tuple[str, ...], *, required: bool = True) -> _Table:
        if key not in self.data and not required:
            return _Table(self.source, self.where(key), {}, allowed)
        if key not in self.data:
            raise self.error(key, "required table missing")
        return _Table(self.source, self.where(key), self.data[key], allowed)

    def array_of_tables(
        self, key: str, allowed: tuple[str, ...], *, required: bool
    ) -> list[_Table]:
        value = self.raw(key, [] if not required else _REQUIRED)
        if not isinstance(value, list):
            raise self.error(key, f"expected an array of tables ([[{key}]]), got {_show(value)}")
        if required and not value:
            raise self.error(key, f"expected at least one [[{key}]] table")
        return [
            _Table(self.source, f"{self.where(key)}[{i}]", v, allowed) for i, v in enumerate(value)
        ]

    def number_table(self, key: str) -> dict[str, float]:
        """A table of str -> number whose keys are not ours to check (passed through)."""
        value = self.raw(key, {})
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table of numbers, got {_show(value)}")
        return {
            k: self.check_number(f"{self.where(key)}.{k}", v, allow_inf=True)
            for k, v in value.items()
        }


def _shape(t: _Table, base: Path) -> ShapeSpec:
    """A shape source (exactly one of SHAPE_SOURCES) and its placement, from an area or obstacle."""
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
            "appendix_i",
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
                "points", f"expected an array of at least 3 [x, y] metres, got {_show(value)}"
            )
        pts = []
        for j, p in enumerate(value):
            if not (isinstance(p, list) and len(p) == 2):
                raise t.error(f"points[{j}]", f"expected [x, y] metres, got {_show(p)}")
            pts.append(
                tuple(t.check_number(f"{t.where('points')}[{j}][{q}]", v) for q, v in enumerate(p))
            )
        return ShapeSpec("points", points=tuple(pts), center_m=center, _where=where)  # type: ignore[arg-type]
    rel = Path(t.string(kind)).expanduser()
    path = (rel if rel.is_absolute() else base / rel).resolve()
    if not path.is_file():
        raise t.error(kind, f"file not found: {path}")
    return ShapeSpec(kind, path=path, _where=where)


def _area(t: _Table, index: int, base: Path) -> AreaSpec:
    weights: dict[str, float] | None = None
    value = t.raw("weights", "auto")
    if isinstance(value, dict):
        w = t.table("weights", WEIGHT_KEYS)
        weights = {k: w.number(k, ge=0) for k in WEIGHT_KEYS if k in REQUIRED_WEIGHTS or w.has(k)}
    elif value != "auto":
        raise t.error(
            "weights",
            f'expected "auto" or a table {{{", ".join(REQUIRED_WEIGHTS)}, '
            f"k_F?, k_AC?, k_O?}}, got {_show(value)}",
        )
    return AreaSpec(
        name=t.string("name", f"area{index}"),
        units=t.integer("units", ge=1),
        shape=_shape(t, base),
        weights=weights,
    )


def _cross_check(s: Scenario) -> None:
    """Rules between keys, checked on load and after overrides."""
    src, ctl = s.source, s.controller
    if s.radio.law not in MESH_LAWS:
        raise ScenarioError(
            f"{src}: radio.law: the swarm network is a mesh of peers; expected one of "
            f"{', '.join(MESH_LAWS)}, got {s.radio.law!r}"
        )
    names = {f.name for f in fields(ChannelParams)}
    bad = sorted(set(s.radio.medium) - names)
    if bad:
        raise ScenarioError(f"{src}: radio.medium: unknown key(s) {bad}; allowed: {sorted(names)}")
    try:
        s.radio.channel_params()
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{src}: radio.medium: {err}") from err
    if s.outputs.tracks == "parquet":  # say so now, not after the run
        missing = [m for m in PARQUET_MODULES if importlib.util.find_spec(m) is None]
        if missing:
            raise ScenarioError(
                f"{src}: outputs.tracks = \"parquet\" needs {' and '.join(missing)}, not "
                "installed: pip install 'swarmlink[parquet]' (or write tracks = \"csv\")"
            )
    if not ctl.d_c_m > ctl.d_0_m:
        raise ScenarioError(
            f"{src}: controller.d_c_m: expected > d_0_m ({ctl.d_0_m:g}), got {_show(ctl.d_c_m)}"
        )
    if not ctl.failsafe_s > ctl.own_stale_s:
        raise ScenarioError(
            f"{src}: controller.failsafe_s: expected > own_stale_s "
            f"({ctl.own_stale_s:g}), got {ctl.failsafe_s:g}"
        )
    if ctl.freeze_alt_m is not None and not ctl.freeze_alt_m < s.units.alt_m:
        raise ScenarioError(
            f"{src}: controller.freeze_alt_m: expected below the release altitude "
            f"units.alt_m ({s.units.alt_m:g}), got {ctl.freeze_alt_m:g}"
        )
    seen: dict[str, int] = {}
    for i, area in enumerate(s.areas):
        if area.name in seen:
            raise ScenarioError(
                f"{src}: areas[{i}].name: {area.name!r} is already the name of "
                f"areas[{seen[area.name]}]"
            )
        seen[area.name] = i
        if area.weights is None and area.units < 2:
            raise ScenarioError(
                f'{src}: areas[{i}].units: weights "auto" (analysis.suggest_params)'
                f" needs at least 2 units, got {area.units}; give a weights table"
            )


def _split_units(total: int, counts: list[int]) -> list[int]:
    """``total`` split in proportion to ``counts``: largest remainder, ties to the earlier area;
    then every area gets at least one (total ≥ len(counts)), taken from the area furthest above
    its quota (ties: the later area)."""
    whole = sum(counts)
    alloc = [total * c // whole for c in counts]
    rem = [total * c % whole for c in counts]
    for i in sorted(range(len(counts)), key=lambda i: (-rem[i], i))[: total - sum(alloc)]:
        alloc[i] += 1
    for i in range(len(counts)):
        if alloc[i] == 0:
            donors = [j for j in range(len(counts)) if alloc[j] >= 2]
            j = max(donors, key=lambda j: (alloc[j] * whole - total * counts[j], j))
            alloc[j] -= 1
            alloc[i] = 1
    return alloc


def _jsonable(value: Any) -> Any:
    if isinstance(value, LocalFrame):
        return {"lat_deg": value.lat0_deg, "lon_deg": value.lon0_deg, "alt_m": value.alt0_m}
    if is_dataclass(value) and not isinstance(value, type):
        out = {
            f.name: _jsonable(getattr(value, f.name))
            for f in fields(value)
            if not f.name.startswith("_")
        }
        if isinstance(value, AreaSpec) and value.weights is None:
            out["weights"] = "auto"
        return out
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def _summary(s: Scenario, areas: list[Area], obstacles: list[Contour]) -> str:
    u, ctl, r = s.units, s.controller, s.radio
    lines = [
        f"scenario {s.name!r} ({s.source}): {s.n_units} units in {len(s.areas)} area(s), "
        f"mode {s.mode}, seed {s.seed}, speedup {s.speedup:g}, time limit {s.time_limit_s:g} s"
    ]
    for spec, area in zip(s.areas, areas, strict=True):
        (centre, radius), p = area.circle, area.params
        lines.append(
            f"  area {spec.name!r}: {spec.units} units, {area.contour.area:.0f} m², stage-1 circle "
            f"r = {radius:.1f} m at ({round(centre.real, 1) + 0.0:g}, {round(centre.imag, 1) + 0.0:g}) m"
        )
        ks = ", ".join(f"{k}={getattr(p, k):.4g}" for k in WEIGHT_KEYS)
        source = "auto" if spec.weights is None else "given"
        lines.append(
            f"    weights ({source}): {ks}; m={p.m:g} kg, d_0={p.d_0:g} m, d_c={p.d_c:g} m"
        )
    lines.append(f"  obstacles: {len(obstacles)}")
    lines.append(
        f"  release: {u.release} of {s.n_units} at ({u.release_center_m[0]:g}, "
        f"{u.release_center_m[1]:g}) m, spacing {u.release_spacing_m:g} m, heading "
        f"{u.release_heading_deg:g}°, alt {u.alt_m:g} m; {u.aircraft} at {u.airspeed_m_s:g} m/s"
    )
    freeze = "none" if ctl.freeze_alt_m is None else f"{ctl.freeze_alt_m:g} m"
    lines.append(
        f"  controller: {ctl.output} setpoints at {ctl.rate_hz:g} Hz, freeze {freeze}; radio: "
        f"{r.law}, R_t {r.R_t_dbm:g} dBm, loss {r.packet_loss:g}, range {r.range_m:g} m"
    )
    return "\n".join(lines)
