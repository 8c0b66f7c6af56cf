"""Reading a scenario file (TOML) into a :class:`~swarmlink.scenario.schema.Scenario`.

Every table's defaults are here, one reader per table; the relations between keys are checked by
:func:`~swarmlink.scenario.schema.cross_check` once the whole scenario is read.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from swarmlink.errors import ScenarioError
from swarmlink.laws.geo import LocalFrame
from swarmlink.laws.mac import MACS
from swarmlink.scenario.schema import (
    DEFAULT_SOURCE,
    DEFAULT_START_UTC,
    FREEZE_ALT_M,
    REF_SPEED_FRACTION,
    REQUIRED_WEIGHTS,
    WEIGHT_KEYS,
    AreaSpec,
    ControllerSpec,
    MavlinkSpec,
    Mode,
    Output,
    OutputsSpec,
    RadioSpec,
    ReleasePattern,
    Scenario,
    TrackFormat,
    UnitsSpec,
    auto_guard_m,
    cross_check,
)
from swarmlink.scenario.shapes import SHAPE_SOURCES, read_shape
from swarmlink.scenario.values import Table, show

_TOP_KEYS = ("scenario", "origin", "areas", "obstacles", "units", "controller", "radio", "outputs",
             "mavlink")
_SCENARIO_KEYS = ("name", "seed", "mode", "speedup", "time_limit_s", "start_utc")
_PLACEMENT_KEYS = ("center_m", "rotation_deg")
_OBSTACLE_KEYS = SHAPE_SOURCES + _PLACEMENT_KEYS
_AREA_KEYS = ("name", "units", *SHAPE_SOURCES, *_PLACEMENT_KEYS, "weights")
_UNITS_KEYS = (
    "release", "release_center_m", "release_spacing_m", "release_heading_deg", "alt_m", "layer_m",
    "layers", "aircraft", "airspeed_m_s", "orbit_radius_m", "final_glide",
)  # fmt: skip
_CONTROLLER_KEYS = (
    "output", "rate_hz", "mass_kg", "ref_speed_max_m_s", "d_0_m", "d_c_m", "peer_age_limit_s",
    "peer_hold_s", "own_stale_s", "failsafe_s", "freeze_alt_m", "switch_quorum", "switch_by_s",
    "guard_m",
)  # fmt: skip
_RADIO_KEYS = ("law", "mac", "R_t_dbm", "packet_loss", "range_m", "medium")
_OUTPUTS_KEYS = ("tracks", "tlog", "can_log", "plot", "animation")
_MAVLINK_KEYS = ("signing_key",)


#: a controller faster than the SITL autopilot's 50 Hz control loop sends setpoints nobody reads
MAX_RATE_HZ = 50.0
#: units.layer_m when left out, per metre of d_0: 1.5 d_0 covers d_0 plus the 5 m by which the
#: default run's gliders strayed from one descent profile (docs/theory.md §17)
LAYER_PER_D0 = 1.5


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file; relative shape paths are relative to its folder."""
    return loads(read_text(path), source=str(path), base_dir=Path(path).resolve().parent)


def read_text(path: str | Path) -> str:
    """A scenario file's text; what keeps it from being read is a ScenarioError naming it."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read scenario file ({err.strerror or err})") from err
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from err


def default() -> Scenario:
    """The embedded default: 12 gliders released in a line into an Appendix-I area."""
    return loads(default_text(), source=DEFAULT_SOURCE)


def default_text() -> str:
    """The embedded default scenario file's text."""
    return resources.files("swarmlink").joinpath("data/default_scenario.toml").read_text("utf-8")


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> Scenario:
    """Validate TOML text; ``base_dir`` (default: the working directory) resolves shape paths."""
    return from_dict(parse_toml(text, source), source, base_dir)


def from_dict(data: dict[str, Any], source: str = "<dict>",
              base_dir: Path | None = None) -> Scenario:
    """Validate a parsed scenario (what TOML gives: tables as dicts), as :func:`loads` does; a
    sweep sets keys in it before it is read."""
    base = Path.cwd() if base_dir is None else Path(base_dir)
    top = Table(source, "", data, _TOP_KEYS)
    scn = top.table("scenario", _SCENARIO_KEYS, required=False)
    origin = top.table("origin", ("lat_deg", "lon_deg", "alt_m"))
    areas = top.array_of_tables("areas", _AREA_KEYS, required=True)
    obstacles = top.array_of_tables("obstacles", _OBSTACLE_KEYS, required=False)
    ctl = top.table("controller", _CONTROLLER_KEYS, required=False)
    units = _units(top.table("units", _UNITS_KEYS, required=False), _d_0_m(ctl))
    scenario = Scenario(
        name=scn.string("name", "default"),
        seed=scn.integer("seed", 1, ge=0),
        mode=Mode(scn.string("mode", Mode.FAST, choices=tuple(Mode))),
        speedup=scn.number("speedup", 2.0, gt=0),
        time_limit_s=scn.number("time_limit_s", 900.0, gt=0),
        start_utc=scn.instant("start_utc", DEFAULT_START_UTC),
        origin=LocalFrame(
            origin.number("lat_deg", ge=-90, le=90),
            origin.number("lon_deg", ge=-180, le=180),
            origin.number("alt_m", 0.0),
        ),
        areas=tuple(_area(t, i, base) for i, t in enumerate(areas)),
        obstacles=tuple(read_shape(t, base) for t in obstacles),
        units=units,
        controller=_controller(ctl, units),
        radio=_radio(top.table("radio", _RADIO_KEYS, required=False)),
        outputs=_outputs(top.table("outputs", _OUTPUTS_KEYS, required=False)),
        mavlink=_mavlink(top.table("mavlink", _MAVLINK_KEYS, required=False)),
        source=source,
    )
    cross_check(scenario)
    return scenario


def parse_toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
        if m:
            msg = f"line {m[1]}, column {m[2]}: invalid TOML: {msg[: m.start()]}"
        else:
            msg = f"invalid TOML: {msg}"
        raise ScenarioError(f"{source}: {msg}") from err


def _d_0_m(ctl: Table) -> float:
    return ctl.number("d_0_m", 10.0, ge=0)


def _units(t: Table, d_0_m: float) -> UnitsSpec:
    return UnitsSpec(
        release=ReleasePattern(t.string("release", "line", choices=tuple(ReleasePattern))),
        release_center_m=t.pair("release_center_m", (-800.0, 0.0)),
        release_spacing_m=t.number("release_spacing_m", 60.0, gt=0),
        release_heading_deg=t.number("release_heading_deg", 90.0),
        alt_m=t.number("alt_m", 260.0, gt=0),
        aircraft=t.string("aircraft", "minisgs"),
        airspeed_m_s=t.number("airspeed_m_s", 12.0, gt=0),
        layer_m=t.number("layer_m", LAYER_PER_D0 * d_0_m, ge=0),
        layers=_layers(t),
        orbit_radius_m=t.number("orbit_radius_m", 30.0, ge=1.0, le=10000.0),  # the SITL's range
        final_glide=t.boolean("final_glide", True),
    )


def _word_or(t: Table, key: str, word: str, left_out: Any, read: Callable[[], Any],
             expected: str) -> Any:
    """None where ``key`` says ``word`` (``left_out``: what a missing key says), else what
    ``read`` makes of it; a value that is neither names both."""
    if t.raw(key, left_out) == word:
        return None
    try:
        return read()
    except ScenarioError:
        raise t.error(key, f"expected {expected}, got {show(t.raw(key))}") from None


def _freeze_alt_m(t: Table) -> float | None:
    """Metres (the default file's 15 when left out, as every other key), or "none" (None: no
    freeze stage, §4.4.2)."""
    return _word_or(t, "freeze_alt_m", "none", FREEZE_ALT_M,
                    lambda: t.number("freeze_alt_m", FREEZE_ALT_M, gt=0),
                    'a number of metres > 0 or "none"')


def _layers(t: Table) -> int | None:
    """"each" (the default, None: every unit its own layer), or how many layers the units share."""
    return _word_or(t, "layers", "each", "each", lambda: t.integer("layers", ge=1),
                    '"each" or an integer ≥ 1')


def _controller(t: Table, units: UnitsSpec) -> ControllerSpec:
    output = Output(t.string("output", "position", choices=tuple(Output)))
    return ControllerSpec(
        output=output,
        rate_hz=t.number("rate_hz", 10.0, gt=0, le=MAX_RATE_HZ),
        mass_kg=t.number("mass_kg", 100.0, gt=0),
        ref_speed_max_m_s=t.number(
            "ref_speed_max_m_s", round(REF_SPEED_FRACTION * units.airspeed_m_s, 9), gt=0
        ),
        d_0_m=_d_0_m(t),
        d_c_m=t.number("d_c_m", math.inf, gt=0, allow_inf=True),
        peer_age_limit_s=t.number("peer_age_limit_s", 3.0, gt=0),
        peer_hold_s=t.number("peer_hold_s", 15.0, gt=0),
        own_stale_s=t.number("own_stale_s", 1.0, gt=0),
        failsafe_s=t.number("failsafe_s", 5.0, gt=0),
        freeze_alt_m=_freeze_alt_m(t),
        switch_quorum=t.number("switch_quorum", 0.75, gt=0, le=1),
        switch_by_s=_switch_by_s(t),
        **_guard(t, units, output),
    )


def _guard(t: Table, units: UnitsSpec, output: Output) -> dict[str, Any]:
    """"auto" (the default): schema.auto_guard_m of the vehicle's parameters, estimated from
    [units] and read from the vehicle by its agent; or metres, fixed."""
    fixed = _word_or(t, "guard_m", "auto", "auto", lambda: t.number("guard_m", ge=0),
                     '"auto" or a number of metres ≥ 0')
    if fixed is None:
        guard = auto_guard_m(units.orbit_radius_m, units.final_glide, output)
        return {"guard_m": guard, "guard_from_vehicle": True}
    return {"guard_m": fixed, "guard_from_vehicle": False}


def _switch_by_s(t: Table) -> float | None:
    """"auto" (None: derived from the release, scenario.descent.switch_by_s), or seconds; inf
    turns the fallback switch off."""
    return _word_or(t, "switch_by_s", "auto", "auto",
                    lambda: t.number("switch_by_s", gt=0, allow_inf=True),
                    '"auto" or a number of seconds > 0 (inf for no fallback)')


def _radio(t: Table) -> RadioSpec:
    return RadioSpec(
        law=t.string("law", "all_to_all"),
        R_t_dbm=t.number("R_t_dbm", -60.0),
        packet_loss=t.number("packet_loss", 0.0, ge=0, lt=1),
        range_m=t.number("range_m", math.inf, gt=0, allow_inf=True),
        medium=t.number_table("medium"),
        mac=t.string("mac", "csma", choices=MACS),
    )


def _mavlink(t: Table) -> MavlinkSpec:
    key = t.raw("signing_key", "")
    if not isinstance(key, str):
        raise t.error("signing_key", f"expected a passphrase string (\"\" = off), got {show(key)}")
    return MavlinkSpec(key)


def _outputs(t: Table) -> OutputsSpec:
    return OutputsSpec(
        tracks=TrackFormat(t.string("tracks", "csv", choices=tuple(TrackFormat))),
        tlog=t.boolean("tlog", True),
        can_log=t.boolean("can_log", True),
        plot=t.boolean("plot", True),
        animation=t.boolean("animation", False),
    )


def _area(t: Table, index: int, base: Path) -> AreaSpec:
    weights: dict[str, float] | None = None
    value = t.raw("weights", "auto")
    if isinstance(value, dict):
        w = t.table("weights", WEIGHT_KEYS)
        weights = {k: w.number(k, ge=0) for k in WEIGHT_KEYS if k in REQUIRED_WEIGHTS or w.has(k)}
    elif value != "auto":
        raise t.error(
            "weights",
            f'expected "auto" or a table {{{", ".join(REQUIRED_WEIGHTS)}, '
            f"k_F?, k_AC?, k_O?}}, got {show(value)}",
        )
    return AreaSpec(
        name=t.string("name", f"area{index}"),
        units=t.integer("units", ge=1),
        shape=read_shape(t, base),
        weights=weights,
    )
