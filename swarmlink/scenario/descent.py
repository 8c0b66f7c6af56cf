"""What the gliders' descent allows a scenario: their sink rate, the release-altitude bound of
Prop 4.3.5 and the latest stage switch (docs/theory.md §9.1, §13).

No flight model here, only the scenario and the laws: the orchestrator (scoring, preflight) and
every agent (its fallback switch) compute the same numbers from the same scenario.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from swarmlink.laws import analysis
from swarmlink.laws.formation import Area
from swarmlink.scenario.schema import Scenario, guarded_areas

#: minisgs sink rate by airspeed, measured with our SITL (README table): (airspeed m/s, sink m/s)
MINISGS_SINK = (
    (5.2, 0.25),
    (6.0, 0.24),
    (7.0, 0.19),
    (8.0, 0.28),
    (10.0, 0.54),
    (12.0, 0.94),
    (15.0, 1.83),
)
SINK_TABLES = {"minisgs": MINISGS_SINK}  # the only airframe whose sink rate we measured

#: the fallback switch comes at this many times the corrected t_m (docs/theory.md §9.1): by
#: Lemma 4.3.4 the swarm has gathered by t_m, so a unit still waiting at 1.5 t_m is waiting for
#: evidence that is not coming (peers unheard), not for the swarm
SWITCH_MARGIN = 1.5
#: ... and at the latest once this share of the lowest unit's descent to the freeze altitude (or
#: the ground) is spent, so stage 2 keeps at least the rest to spread (docs/theory.md §9.1)
SWITCH_BY_DESCENT = 0.5


def sink_rate_m_s(aircraft: str, airspeed_m_s: float) -> float:
    """Still-air sink rate at ``airspeed_m_s``: measured for minisgs; NaN for a model we have not
    measured (no sink rate is better than minisgs' applied to another airframe)."""
    table = SINK_TABLES.get(aircraft)
    if table is None:
        return math.nan
    v, w = zip(*table, strict=True)
    return float(np.interp(airspeed_m_s, v, w))


def convergence_bound_s(scn: Scenario, steered: Sequence[Area] | None = None) -> float:
    """t_m of the reference points from the release pattern, the largest over the two-stage areas:
    the corrected Lemma 4.3.4 time, or the farthest unit's travel to the stage-1 circle at
    ``ref_speed_max_m_s`` if longer (docs/theory.md §13). 0 when no two-stage area has two units;
    NaN when the X-swarm hypothesis fails for a release. ``steered``: the guarded areas, if built."""
    if steered is None:
        steered = guarded_areas(scn.formation_areas(), scn.controller.guard_m)
    z0 = scn.release_positions()
    assignment = scn.assignment()
    worst = 0.0
    for a, area in enumerate(steered):
        zz = z0[assignment == a]
        if zz.size < 2 or not area.params.two_stage:
            continue
        try:
            b = analysis.convergence_from_release(zz, area)
        except ValueError:
            return math.nan  # the X-swarm hypothesis fails for this release: no bound
        centre, r = area.circle
        travel = float(np.max(np.abs(zz - centre)) - r) / scn.controller.ref_speed_max_m_s
        worst = max(worst, b.corrected_s, travel)
    return worst


def release_altitude_bound_m(scn: Scenario, steered: Sequence[Area] | None = None) -> float:
    """The glider form of Prop 4.3.5 with the corrected t_m, per area; the largest.

    The sink rate is the vehicle's at its airspeed (minisgs table, README), so h > w·t_m; NaN
    (null) for an aircraft whose sink rate we have not measured, or when t_m is NaN.
    """
    sink = sink_rate_m_s(scn.units.aircraft, scn.units.airspeed_m_s)
    if not math.isfinite(sink):
        return math.nan
    t_m = convergence_bound_s(scn, steered)
    return analysis.release_altitude_glider(t_m, sink) if math.isfinite(t_m) else math.nan


def switch_cap_s(scn: Scenario) -> float:
    """The latest fallback switch: ``SWITCH_BY_DESCENT`` of the lowest unit's descent at its sink
    rate from ``units.alt_m`` to ``freeze_alt_m`` (the ground without a freeze); inf for an
    aircraft whose sink rate we have not measured."""
    sink = sink_rate_m_s(scn.units.aircraft, scn.units.airspeed_m_s)
    if not (math.isfinite(sink) and sink > 0):
        return math.inf
    floor = scn.controller.freeze_alt_m or 0.0
    return SWITCH_BY_DESCENT * max(0.0, scn.units.alt_m - floor) / sink


def switch_by_s(scn: Scenario, steered: Sequence[Area] | None = None) -> float:
    """``controller.switch_by_s`` resolved: the number given (inf: no fallback), or for "auto"
    ``SWITCH_MARGIN`` × t_m capped at :func:`switch_cap_s`, the cap alone where t_m is NaN or 0."""
    given = scn.controller.switch_by_s
    if given is not None:
        return given
    cap = switch_cap_s(scn)
    t_m = convergence_bound_s(scn, steered)
    if not (math.isfinite(t_m) and t_m > 0):
        return cap
    return min(SWITCH_MARGIN * t_m, cap)
