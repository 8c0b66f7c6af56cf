"""The scenario's schema: frozen dataclasses, every default filled in, every path absolute.

A :class:`Scenario` is what :func:`swarmlink.scenario.load` returns; its methods derive what the
parts need (contours, formation areas, release positions). The closed sets of values are enums
(``str`` subclasses, so they compare with and serialise as their TOML spelling).
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from swarmlink.errors import ContourError, ParameterError, ScenarioError
from swarmlink.laws.analysis import suggest_params, thesis_damping
from swarmlink.laws.channel import ChannelParams
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area, FormationParams
from swarmlink.laws.geo import LocalFrame
from swarmlink.scenario.shapes import ShapeSpec
from swarmlink.scenario.values import Table, show


class Mode(StrEnum):
    FAST = "fast"  # one process, lock-stepped, seeded
    SITL = "sitl"  # real processes on 127.0.0.1


class ReleasePattern(StrEnum):
    LINE = "line"  # abreast, perpendicular to the heading
    RING = "ring"  # facing the centre
    GRID = "grid"


class Output(StrEnum):
    """What an agent sends its vehicle."""

    VELOCITY = "velocity"  # SET_POSITION_TARGET_GLOBAL_INT, velocity only
    ATTITUDE = "attitude"  # SET_ATTITUDE_TARGET
    POSITION = "position"  # SET_POSITION_TARGET_GLOBAL_INT, position only


class TrackFormat(StrEnum):
    CSV = "csv"
    PARQUET = "parquet"


PARQUET_MODULES = ("pandas", "pyarrow")  # what tracks = "parquet" writes with (extra [parquet])
WEIGHT_KEYS = ("k_A1", "k_A2", "k_R2", "k_M", "k_F", "k_AC", "k_O")
REQUIRED_WEIGHTS = ("k_A1", "k_A2", "k_R2", "k_M")  # k_F defaults to thesis_damping, k_AC, k_O to 0
#: Reference-point speed limit as a fraction of the glider's airspeed when not given (our choice:
#: leaves the autopilot 20 % of airspeed to correct cross-track error).
REF_SPEED_FRACTION = 0.8
#: controller.freeze_alt_m when left out: the default file's
FREEZE_ALT_M = 15.0
#: controller.guard_m = "auto" without a final glide: the vehicle's orbit radius plus this (a
#: glider holds the orbit round a reference that has stopped to within a few metres)
GUARD_MARGIN_M = 5.0
#: controller.guard_m = "auto" with a final glide onto the point: our SITL's touchdowns were
#: 1.1–5.4 m from it (docs/theory.md §17), and this is about three times that
FINAL_GLIDE_GUARD_M = 15.0
DEFAULT_SOURCE = "<default>"
#: the instant fast mode's sim time 0 is dated at (tlog, SYSTEM_TIME) unless a scenario says:
#: fixed, so that a seed's outputs stay byte-identical
DEFAULT_START_UTC = datetime(2026, 1, 1, tzinfo=UTC)


@dataclass(frozen=True)
class AreaSpec:
    name: str
    units: int
    shape: ShapeSpec
    weights: dict[str, float] | None  # None means "auto" (analysis.suggest_params)


@dataclass(frozen=True)
class UnitsSpec:
    release: ReleasePattern
    release_center_m: tuple[float, float]  # east, north of the pattern's centre
    release_spacing_m: float
    release_heading_deg: float  # compass: 0 north, 90 east
    alt_m: float  # release altitude above the origin's ground (of the lowest unit)
    aircraft: str  # JSBSim model name
    airspeed_m_s: float
    layer_m: float = 0.0  # layer j is j × layer_m above alt_m (altitude layers)
    layers: int | None = None  # how many layers the units share; None: one each
    orbit_radius_m: float = 30.0  # each vehicle's ORBIT_RADIUS_M: the circle it flies round a point
    final_glide: bool = True  # each vehicle's FINAL_GLIDE: it lands on its point, or circles down


@dataclass(frozen=True)
class ControllerSpec:
    output: Output
    rate_hz: float
    mass_kg: float  # reference-point mass m in m z̈ = u
    ref_speed_max_m_s: float
    d_0_m: float  # operational diameter (4.4.1)
    d_c_m: float  # sensing/communication range for F_M (4.4.8); inf for none
    peer_age_limit_s: float
    peer_hold_s: float  # a peer silent past peer_age_limit_s counts for the switch this long
    own_stale_s: float
    failsafe_s: float
    freeze_alt_m: float | None  # None: no freeze stage (§4.4.2)
    switch_quorum: float
    switch_by_s: float | None  # a unit still in stage 1 this long after release switches; None: "auto"
    guard_m: float  # reference points keep this far inside an area, so touchdowns land inside
    #: guard_m = "auto": :func:`auto_guard_m` of what the agent reads from its vehicle; guard_m
    #: is then the estimate from units.orbit_radius_m and units.final_glide
    guard_from_vehicle: bool = False


#: The swarm's RF channel (docs/theory.md §22): R_0 at 10 cm with a CC2591-class range
#: extender and 3 dBi antennas, dBm; the CIR threshold before despreading (the CC2420 spreads 4 bits
#: over 32 chips, 9 dB processing gain, so 0.01 on air is about the thesis' γ_t = 0.1 after it).
SWARM_R0_DBM = -5.0
SWARM_GAMMA_T = 0.01
#: γ_t under mac = "csma", where only overlapping packets interfere: 0 dB SINR, where the
#: 802.15.4 O-QPSK reception curve (which includes the despreading) passes 89 % for a 72-byte beacon
SWARM_GAMMA_T_CSMA = 1.0
MESH_LAWS = ("all_to_all", "fixed")  # the swarm network is a mesh of peers (§5.1)


@dataclass(frozen=True)
class RadioSpec:
    law: str  # mesh power-control law, one of MESH_LAWS
    R_t_dbm: float  # target received power R_t (thesis §5.1, 5.1.9)
    packet_loss: float
    range_m: float
    medium: dict[str, float]  # ChannelParams overrides, checked on load
    mac: str = "csma"  # one of laws.mac.MACS: airtime with CSMA-CA, or the thesis' CDMA

    def channel_params(self) -> ChannelParams:
        """The swarm channel with ``medium``'s overrides (validated by :func:`cross_check`)."""
        gamma_t = SWARM_GAMMA_T_CSMA if self.mac == "csma" else SWARM_GAMMA_T
        base = ChannelParams(r0_dbm=SWARM_R0_DBM, gamma_t=gamma_t)
        return replace(base, **self.medium)  # type: ignore[arg-type]


@dataclass(frozen=True)
class OutputsSpec:
    tracks: TrackFormat
    tlog: bool
    can_log: bool
    plot: bool  # plot.png and timeline.png
    animation: bool = False  # animation.mp4 (ffmpeg) or .gif (Pillow): slow, so off by default


@dataclass(frozen=True)
class MavlinkSpec:
    """MAVLink 2 signing of the swarm's links: off when the passphrase is empty (the default).
    The passphrase never leaves the process in a file: ``outcome.json`` says only ``signing``."""

    signing_key: str = field(default="", repr=False)

    @property
    def signing(self) -> bool:
        return bool(self.signing_key)


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario: every default filled in, every path absolute."""

    name: str
    seed: int
    mode: Mode
    speedup: float
    time_limit_s: float
    start_utc: datetime  # fast mode's sim time 0 as a date (sitl mode's is the wall clock's)
    origin: LocalFrame
    areas: tuple[AreaSpec, ...]
    obstacles: tuple[ShapeSpec, ...]
    units: UnitsSpec
    controller: ControllerSpec
    radio: RadioSpec
    outputs: OutputsSpec
    mavlink: MavlinkSpec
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
        weights with k_F = thesis_damping (§4.5) unless set; d_0, d_c from the controller.

        Auto weights are sized for the stage-1 circle of the guarded contour, where the switch is
        judged, and carry that circle (docs/theory.md §14, §17); an inset that leaves nothing falls
        back to the real area, and preflight says why."""
        ctl = self.controller
        out = []
        for i, (area, contour) in enumerate(zip(self.areas, self.contours(), strict=True)):
            try:
                if area.weights is None:
                    try:
                        steered = contour.inset(ctl.guard_m)
                    except ContourError:
                        steered = contour
                    sug = suggest_params(
                        contour, area.units, m=ctl.mass_kg, d_0=ctl.d_0_m, steered=steered,
                        grow_circle=True, obstacles=self.obstacle_contours(),
                    )
                    params, circle = sug.params, sug.circle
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
                    circle = None  # the guarded contour's own (guarded_areas)
                params = params.with_(d_0=ctl.d_0_m, d_c=ctl.d_c_m)
            except ParameterError as err:
                raise ScenarioError(f"{self.source}: areas[{i}].weights: {err}") from err
            out.append(Area(contour, params, circle))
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
        if u.release == ReleasePattern.RING:
            theta = 2.0 * np.pi * k / n  # compass angle about the centre
            return centre + n * s / (2.0 * np.pi) * (np.sin(theta) + 1j * np.cos(theta))
        h = math.radians(u.release_heading_deg)
        fwd = complex(math.sin(h), math.cos(h))  # along the heading, east + i·north
        right = fwd * -1j
        if u.release == ReleasePattern.LINE:
            return centre + right * s * (k - (n - 1) / 2.0)
        cols = math.isqrt(n - 1) + 1  # ceil(√N)
        rows = -(-n // cols)
        row, col = np.divmod(k, cols)
        return centre + s * ((col - (cols - 1) / 2.0) * right + ((rows - 1) / 2.0 - row) * fwd)

    def release_altitudes_m(self) -> np.ndarray:
        """(N,) release altitude above the origin's ground: alt_m + layer × layer_m.

        Altitude layers keep gliders apart in the air (docs/theory.md §17): gliders of one type at
        one airspeed sink alike (all 12 of the default run stay within 5 m of each other's descent
        the whole flight), so two units released ``layer_m`` apart stay about that far apart
        vertically, wherever their orbits cross, until the lower one lands."""
        return self.units.alt_m + self.units.layer_m * self.release_layers()

    def release_layers(self) -> np.ndarray:
        """(N,) each unit's altitude layer: unit k its own (layer k) unless ``units.layers`` caps
        the count, and then the layer whose units are farthest from it at release.

        Greedy in unit order: a layer with no unit yet is farthest of all, so the first L units take
        layers 0 … L − 1 and the rest join the layer whose nearest member is farthest (ties to the
        lower layer). Units that share a layer rely on horizontal distance alone; released far
        apart, they stay so (docs/theory.md §17, "Separation in the air")."""
        n = self.n_units
        if self.units.layers is None or self.units.layers >= n:
            return np.arange(n)  # what the greedy rule gives: every unit finds an empty layer
        z = self.release_positions()
        layer = np.empty(n, dtype=int)
        for k in range(n):
            nearest = np.full(self.units.layers, np.inf)  # per layer: its member nearest unit k
            np.minimum.at(nearest, layer[:k], np.abs(z[:k] - z[k]))
            layer[k] = int(np.argmax(nearest))
        return layer

    def release_headings_deg(self) -> np.ndarray:
        """(N,) compass heading at release: line/grid the pattern's heading; ring towards the centre."""
        n = self.n_units
        if self.units.release == ReleasePattern.RING:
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
        t = Table(
            self.source, "scenario", {k: v for k, v in given.items() if v is not None}, tuple(given)
        )
        changes: dict[str, Any] = {}
        if seed is not None:
            changes["seed"] = t.integer("seed", ge=0)
        if mode is not None:
            changes["mode"] = Mode(t.string("mode", choices=tuple(Mode)))
        if speedup is not None:
            changes["speedup"] = t.number("speedup", gt=0)
        if units is not None:
            n_areas = len(self.areas)
            u = Table(self.source, "", {"units (override)": units}, ("units (override)",))
            total = u.integer("units (override)", ge=n_areas)
            counts = split_units(total, [area.units for area in self.areas])
            changes["areas"] = tuple(
                replace(area, units=n) for area, n in zip(self.areas, counts, strict=True)
            )
        out = replace(self, **changes)
        cross_check(out)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-able resolved scenario: every field in declaration order, inf as "inf", paths as
        strings, origin as {lat_deg, lon_deg, alt_m}, weights None as "auto", layers None as
        "each"."""
        out = jsonable(self)
        assert isinstance(out, dict)
        return out



def auto_guard_m(orbit_radius_m: float, final_glide: bool, output: Output) -> float:
    """``guard_m = "auto"``: how far from its reference a vehicle may touch down. On the point
    after a final glide onto a position target; anywhere on its orbit without one, or when it is
    sent velocities or attitudes (docs/theory.md §17)."""
    if final_glide and output == Output.POSITION:
        return FINAL_GLIDE_GUARD_M
    return orbit_radius_m + GUARD_MARGIN_M


def guarded_areas(areas: Sequence[Area], guard_m: float) -> tuple[Area, ...]:
    """The areas the agents steer reference points into: each inset by ``guard_m``, so a glider
    landing near its reference lands inside the real area (:func:`auto_guard_m`). The weights
    stay the real area's; the stage-1 circle is the inset's own (or the one given by hand), so
    "gathered" and "inside" are judged on the contour the references are steered into
    (docs/theory.md §5, §17)."""
    return tuple(Area(a.contour.inset(guard_m), a.params, a.stage1_circle) for a in areas)


def cross_check(s: Scenario) -> None:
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
        params = s.radio.channel_params()
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{src}: radio.medium: {err}") from err
    if s.radio.mac == "csma" and params.cca_mode != 2 and not params.cca_dbm > params.noise_floor_dbm:
        raise ScenarioError(
            f"{src}: radio.medium.cca_dbm: {params.cca_dbm:g} dBm is not above the noise floor "
            f"({params.noise_floor_dbm:g} dBm): under mac = \"csma\" no CCA would find the channel clear"
        )
    if s.outputs.tracks == TrackFormat.PARQUET:  # say so now, not after the run
        missing = [m for m in PARQUET_MODULES if importlib.util.find_spec(m) is None]
        if missing:
            raise ScenarioError(
                f"{src}: outputs.tracks = \"parquet\" needs {' and '.join(missing)}, not "
                "installed: pip install 'swarmlink[parquet]' (or write tracks = \"csv\")"
            )
    if not ctl.d_c_m > ctl.d_0_m:
        raise ScenarioError(
            f"{src}: controller.d_c_m: expected > d_0_m ({ctl.d_0_m:g}), got {show(ctl.d_c_m)}"
        )
    if not ctl.peer_hold_s >= ctl.peer_age_limit_s:
        raise ScenarioError(
            f"{src}: controller.peer_hold_s: expected ≥ peer_age_limit_s "
            f"({ctl.peer_age_limit_s:g}): a peer is held only once it is silent, got "
            f"{show(ctl.peer_hold_s)}"
        )
    if not ctl.failsafe_s > ctl.own_stale_s:
        raise ScenarioError(
            f"{src}: controller.failsafe_s: expected > own_stale_s "
            f"({ctl.own_stale_s:g}), got {ctl.failsafe_s:g}"
        )
    if ctl.freeze_alt_m is not None and not ctl.freeze_alt_m < s.units.alt_m:
        raise ScenarioError(
            f"{src}: controller.freeze_alt_m: expected below the release altitude "
            f"units.alt_m ({s.units.alt_m:g}), got {ctl.freeze_alt_m:g} ({FREEZE_ALT_M:g} when "
            'left out; "none" for no freeze stage)'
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


def split_units(total: int, counts: list[int]) -> list[int]:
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


def jsonable(value: Any) -> Any:
    if isinstance(value, LocalFrame):
        return {"lat_deg": value.lat0_deg, "lon_deg": value.lon0_deg, "alt_m": value.alt0_m}
    if isinstance(value, MavlinkSpec):  # the passphrase is a secret: say only whether it is set
        return {"signing": value.signing}
    if is_dataclass(value) and not isinstance(value, type):
        out = {
            f.name: jsonable(getattr(value, f.name))
            for f in fields(value)
            if not f.name.startswith("_")
        }
        if isinstance(value, AreaSpec) and value.weights is None:
            out["weights"] = "auto"
        if isinstance(value, ControllerSpec) and value.switch_by_s is None:
            out["switch_by_s"] = "auto"
        if isinstance(value, UnitsSpec) and value.layers is None:
            out["layers"] = "each"
        return out
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, datetime):
        return value.isoformat().replace("+00:00", "Z")
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple | list):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    return value

