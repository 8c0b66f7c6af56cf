"""Everything a run needs that a scenario can get wrong, found before the run writes anything.

``swarmlink check`` and ``swarmlink run`` both call :func:`preflight`, so what one passes the other
runs. Errors (:class:`ScenarioError`, one line naming the file, the key, the value and what was
expected) are what no run could start with: a contour that is not one, an aircraft JSBSim does
not have, an airspeed outside its envelope, an area the guard inset leaves empty, more units than
system ids and radio addresses. Warnings are what would start and cannot succeed: a release below
the release-altitude bound, or farther from its area than the gliders can glide, or an area far
from the origin of the local frame. They print in both commands and go into ``outcome.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmlink.adapters.can import MAX_RADIO_NODE_ID
from swarmlink.errors import ContourError, ParameterError, ScenarioError
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area
from swarmlink.parts.agent.config import guarded_areas
from swarmlink.parts.vehicle.fdm import envelope_of
from swarmlink.scenario import Scenario, default, load
from swarmlink.scenario.check import summary
from swarmlink.scenario.descent import release_altitude_bound_m, sink_rate_m_s

#: MAVLink system ids of the units are 1..N and their radio node ids too; 255 is the ground station's
MAX_UNITS = min(MAX_RADIO_NODE_ID, 254)
#: beyond this the local tangent plane bends away from the ground by d²/2R ≥ 200 m: the scenario's
#: metres no longer mean the ground's, so an area this far out is almost surely a wrong origin
FAR_FROM_ORIGIN_M = 50_000.0
#: one layer per unit spanning more than this × the lowest release: the top unit's descent is
#: over three times the lowest's (100 units 15 m apart from 400 m: a flight of over 2000 s)
LAYER_SPAN_PER_ALT = 2.0


@dataclass(frozen=True)
class Preflight:
    """A scenario that can run: its formation areas, obstacles, guarded areas and the warnings."""

    areas: list[Area]
    obstacles: list[Contour]
    guarded: tuple[Area, ...]
    warnings: list[str] = field(default_factory=list)


def preflight(scn: Scenario) -> Preflight:
    """The scenario checked as the run will use it; raises ScenarioError on what cannot run."""
    src = scn.source
    areas = scn.formation_areas()
    obstacles = scn.obstacle_contours()
    if scn.n_units > MAX_UNITS:
        raise ScenarioError(
            f"{src}: areas[].units: {scn.n_units} units in all; at most {MAX_UNITS} fit the units' "
            f"MAVLink system ids and radio node ids (1..{MAX_UNITS})"
        )
    guard, auto = scn.controller.guard_m, scn.controller.guard_from_vehicle
    try:
        guarded = guarded_areas(areas, guard)
    except ContourError as err:
        said = f"{guard:g} (auto, from [units])" if auto else f"{guard:g}"
        raise ScenarioError(
            f"{src}: controller.guard_m = {said}: {err}; give a larger area or a smaller guard"
        ) from None
    u = scn.units
    try:
        env = envelope_of(u.aircraft)
    except ParameterError as err:
        raise ScenarioError(f"{src}: units.aircraft = {u.aircraft!r}: {err}") from None
    if not env.airspeed_min_m_s <= u.airspeed_m_s <= env.airspeed_max_m_s:
        raise ScenarioError(
            f"{src}: units.airspeed_m_s = {u.airspeed_m_s:g}: expected {u.aircraft}'s envelope, "
            f"{env.airspeed_min_m_s:g}..{env.airspeed_max_m_s:g} m/s"
        )
    return Preflight(areas, obstacles, guarded, _warnings(scn, areas))


def check(path: str | Path | None) -> tuple[bool, str]:
    """``swarmlink check``: (True, the summary and any warnings) or (False, the error). ``None``
    checks the embedded default."""
    try:
        scn = default() if path is None else load(path)
        pre = preflight(scn)
    except ScenarioError as err:
        return False, str(err)
    return True, "\n".join([summary(scn, pre.areas, pre.obstacles),
                            *(f"warning: {w}" for w in pre.warnings)])


def _warnings(scn: Scenario, areas: list[Area]) -> list[str]:
    src, u = scn.source, scn.units
    out: list[str] = []
    for spec, area in zip(scn.areas, areas, strict=True):
        far = float(np.max(np.abs(area.contour.z)))
        if far > FAR_FROM_ORIGIN_M:
            out.append(f"{src}: area {spec.name!r} reaches {far / 1000:.0f} km from the origin "
                       f"(over {FAR_FROM_ORIGIN_M / 1000:.0f} km): is [origin] right?")
    sink = sink_rate_m_s(u.aircraft, u.airspeed_m_s)
    if math.isfinite(sink) and sink > 0:
        reach = u.alt_m * u.airspeed_m_s / sink
        z0, assignment = scn.release_positions(), scn.assignment()
        gaps = [_distance_to(areas[int(assignment[k])].contour, z0[k]) for k in range(z0.size)]
        worst = int(np.argmax(gaps))
        if gaps[worst] > reach:
            out.append(
                f"{src}: units.alt_m = {u.alt_m:g}: from there a {u.aircraft} at "
                f"{u.airspeed_m_s:g} m/s glides about {reach:.0f} m in still air, but unit "
                f"{worst + 1} is released {gaps[worst]:.0f} m from its area: units will land short"
            )
    span = float(np.ptp(scn.release_altitudes_m()))
    if u.layers is None and span > LAYER_SPAN_PER_ALT * u.alt_m:
        out.append(
            f"{src}: units.layers = \"each\": {scn.n_units} units in layers {u.layer_m:g} m "
            f"apart span {span:.0f} m above units.alt_m = {u.alt_m:g}: the highest descends "
            f"{1 + span / u.alt_m:.1f}× as far as the lowest; units.layers = L shares L layers "
            "(docs/theory.md §17)"
        )
    bound = release_altitude_bound_m(scn)
    if math.isfinite(bound) and u.alt_m < bound:
        out.append(
            f"{src}: units.alt_m = {u.alt_m:g}: below the release-altitude bound "
            f"{bound:.0f} m (docs/theory.md): units may land before the formation settles"
        )
    return out


def _distance_to(contour: Contour, z: complex) -> float:
    """How far ``z`` is from the area: 0 inside, else to its boundary."""
    if contour.winding_number([z])[0]:
        return 0.0
    return float(contour.distance_to_boundary([z])[0])
