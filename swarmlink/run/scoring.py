"""Scoring a run: ``outcome.json``'s units and metrics from what was recorded (both modes).

Byte-identical for the same scenario and seed in fast mode: everything rounded, nothing timed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import numpy as np

from swarmlink.adapters.contracts import HubCounters, TickRecord
from swarmlink.laws import metrics
from swarmlink.parts.agent.controller import LANDED_ALT_M
from swarmlink.parts.radio.host import RADIO_PERIOD_S
from swarmlink.run.recording import Recorder
from swarmlink.scenario import Scenario
from swarmlink.scenario.descent import release_altitude_bound_m, switch_by_s


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("swarmlink", "jsbsim", "pymavlink", "python-can", "cantools", "numpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _r(x: float, nd: int = 6) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


#: sitl mode kept up when at least this share of the controller ticks and radio packets due were made
KEEP_UP_RATIO = 0.9


def outcome(
    scn: Scenario,
    rec: Recorder,
    hub: HubCounters | None,
    duration_s: float,
    lost: list[int],
    interrupted: str | None = None,
    warnings: Sequence[str] = (),
    rejected: dict[str, dict[str, int] | None] | None = None,
    events: Sequence[dict[str, Any]] = (),
) -> dict[str, Any]:
    """The scored run. ``hub``: the swarm network's counters (None: its process died unrecorded,
    so delivery is unknown). ``interrupted`` (the signal's name, SIGINT for Ctrl-C): the run
    stopped at ``duration_s`` as a time limit would stop it, so units still in the air have no
    touchdown and count as lost; the outcome says so with ``interrupted_at_s`` and
    ``interrupted_by``. ``warnings``: what the preflight said of the scenario. ``rejected``: what each
kind of process refused (bad bytes, forged senders, foreign clock steps), by kind, summed over
units; None for a process whose counters are missing. ``events``: what happened to the processes
(sitl mode's children), merged by time with the network events read off the tracks."""
    units, deployed = _units(scn, rec, lost)
    for entry, switched in zip(units, stage_switches(rec), strict=True):
        entry["stage_switch"] = switched
    m: dict[str, Any] = {"units_deployed": len(deployed), "units_lost": len(lost)}
    # of every unit released: a lost unit, or one without a touchdown, is not inside
    m["inside_fraction"] = _r(float(np.mean([u["inside"] for u in units])) if units else 0.0)
    m.update(_spread(scn, deployed))
    closest, conflicts = air_separation(scn, rec)
    m["min_air_separation_m"], m["air_conflicts"] = _r(closest, 3), len(conflicts)
    switch = _stage_switch(rec, scn)
    m["stage_switch_t_s"], m["stage_switch_alt_m"] = _r(switch[0], 3), _r(switch[1], 3)
    m["release_altitude_bound_m"] = _r(release_altitude_bound_m(scn), 3)
    m["switch_by_s"] = _r(switch_by_s(scn), 3)  # the fallback switch's time (null: none)
    m["duration_s"] = _r(duration_s, 3)
    hub_known = hub is not None
    if hub is None:  # its process died unrecorded: no counts, a delivery ratio of null
        none = np.zeros((scn.n_units, scn.n_units), np.int64)
        hub = HubCounters(none, none)
    m["packet_delivery_ratio"] = _r(hub.packet_delivery_ratio)
    m["packets_delivered"], m["packets_dropped"] = int(hub.delivered.sum()), int(hub.dropped.sum())
    m["radio_energy_mJ"] = _r(float(rec.can_log.energy_mJ.sum()), 3)
    result: dict[str, Any] = {
        "scenario": scn.to_dict(), "units": units, "metrics": m, "versions": _versions()
    }
    result["air_conflicts"] = conflicts
    result["events"] = merge_events(network_events(scn, rec), events)
    for entry in units:
        entry["hand_flown"] = hand_flown(result["events"], entry["id"])
    result["warnings"] = list(warnings)
    result["rejected"] = dict(rejected or {})
    if interrupted:
        result["interrupted_at_s"] = _r(duration_s, 3)
        result["interrupted_by"] = interrupted
    result["problems"] = problems(scn, rec, result, hub_known, interrupted)
    return result


def problems(
    scn: Scenario, rec: Recorder, result: dict[str, Any], hub_known: bool,
    interrupted: str | None,
) -> list[dict[str, Any]]:
    """What went wrong, each with a count and the units concerned: an empty list is the only
    success. A score must never read as a success where the swarm failed."""
    units, m = result["units"], result["metrics"]
    out: list[dict[str, Any]] = []

    def add(kind: str, ids: list[int], text: str) -> None:
        if ids:
            out.append({"problem": kind, "count": len(ids), "units": ids, "text": text})

    lost = [u["id"] for u in units if u["lost"]]
    add("units_lost", lost, f"{len(lost)} of {len(units)} units lost (no touchdown, or their "
        "vehicle died)")
    airborne = [k + 1 for k, w in enumerate(rec.watch) if w.touchdown is None]
    if not interrupted and m["duration_s"] is not None and m["duration_s"] >= scn.time_limit_s - 1e-6:
        add("time_limit", airborne, f"the time limit ({scn.time_limit_s:g} s) ended the run with "
            f"{len(airborne)} units in the air")
    if interrupted:
        add("interrupted", airborne, f"{interrupted} stopped the run at "
            f"{result['interrupted_at_s']} s with {len(airborne)} units in the air")
    in_obstacle = [u["id"] for u in units if u.get("in_obstacle")]
    add("landed_in_obstacle", in_obstacle, f"{len(in_obstacle)} units landed inside an obstacle")
    outside = [u["id"] for u in units
               if u["touchdown"] is not None and not u["inside"] and not u.get("in_obstacle")]
    add("landed_outside", outside, f"{len(outside)} units landed outside their area")
    d0 = scn.controller.d_0_m
    close = _closer_than(units, d0)
    add("separation_below_d0", close, f"{len(close)} units landed closer than d_0 = {d0:g} m to "
        "another")
    in_conflict = sorted({u for c in result["air_conflicts"] for u in c["units"]})
    add("air_conflicts", in_conflict, f"{m['air_conflicts']} pairs of gliders came closer than "
        f"d_0 = {d0:g} m in the air (closest {m['min_air_separation_m']} m)")
    if m["units_deployed"] and any(a.params.two_stage for a in scn.formation_areas()) and (
            m["stage_switch_t_s"] is None):
        add("no_stage_switch", [u["id"] for u in units], "no unit ever switched to stage 2 "
            "(the formation inside the area never began)")
    if not hub_known:
        add("network_unknown", [u["id"] for u in units], "the swarm network's counters are "
            "missing (its process died unrecorded): packet delivery is unknown")
    return out


def air_separation(scn: Scenario, rec: Recorder) -> tuple[float, list[dict[str, Any]]]:
    """Closest approach of two gliders both in the air (3-D, at the controller's ticks; sitl-mode
    agents tick at their own instants, so rows are binned to the tick period), and every pair that
    came closer than d_0: its units, the first and the closest instant, how close. NaN when no two
    gliders flew at once."""
    dt, d0 = 1.0 / scn.controller.rate_hz, scn.controller.d_0_m
    down_at = [w.touchdown_t_s if w.touchdown is not None else math.inf for w in rec.watch]
    bins: dict[int, dict[int, tuple[float, float, float]]] = {}
    for k, r in rec.tracks:
        if r.t_s < down_at[k] and r.alt_m > LANDED_ALT_M:
            bins.setdefault(round(r.t_s / dt), {})[k] = (r.z.real, r.z.imag, r.alt_m)
    closest = math.inf
    pairs: dict[tuple[int, int], dict[str, Any]] = {}
    for b in sorted(bins):
        row = bins[b]
        if len(row) < 2:
            continue
        ks = np.array(list(row))
        p = np.array([row[k] for k in ks])
        d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))
        iu = np.triu_indices(len(ks), 1)
        closest = min(closest, float(d[iu].min()))
        for i, j in zip(*np.nonzero(np.triu(d < d0, 1)), strict=True):
            key = (min(int(ks[i]), int(ks[j])) + 1, max(int(ks[i]), int(ks[j])) + 1)
            c = pairs.setdefault(key, {"units": list(key), "first_t_s": round(b * dt, 3),
                                       "closest_t_s": round(b * dt, 3), "closest_m": math.inf})
            if d[i, j] < c["closest_m"]:
                c["closest_m"], c["closest_t_s"] = float(d[i, j]), round(b * dt, 3)
    conflicts = [{**c, "closest_m": round(c["closest_m"], 3)} for _, c in sorted(pairs.items())]
    return (closest if math.isfinite(closest) else math.nan), conflicts


def _closer_than(units: list[dict[str, Any]], d0: float) -> list[int]:
    """Ids of the units whose touchdown has another unit's within ``d0``."""
    down = [(u["id"], complex(u["touchdown"]["x_m"], u["touchdown"]["y_m"])) for u in units
            if u["touchdown"] is not None]
    if len(down) < 2:
        return []
    nn = metrics.nearest_neighbour([zz for _, zz in down])
    return [uid for (uid, _), d in zip(down, nn, strict=True) if d < d0]


def _units(
    scn: Scenario, rec: Recorder, lost: list[int]
) -> tuple[list[dict[str, Any]], list[tuple[int, complex]]]:
    """Per unit: its area, release, touchdown and whether it is inside; and (area, touchdown z)
    of every unit deployed."""
    frame, z0, assignment = scn.origin, scn.release_positions(), scn.assignment()
    alt0 = scn.release_altitudes_m()
    contours, obstacles = scn.contours(), scn.obstacle_contours()
    units: list[dict[str, Any]] = []
    deployed: list[tuple[int, complex]] = []
    for k, w in enumerate(rec.watch):
        rel_lat, rel_lon, _ = frame.to_geodetic(z0[k].real, z0[k].imag, 0.0)
        entry: dict[str, Any] = {
            "id": k + 1,
            "area": scn.areas[int(assignment[k])].name,
            "release": {
                "lat_deg": _r(float(rel_lat), 7), "lon_deg": _r(float(rel_lon), 7),
                "x_m": _r(z0[k].real, 3), "y_m": _r(z0[k].imag, 3), "alt_m": _r(float(alt0[k]), 3),
            },
            "lost": k in lost,
            "touchdown": None,
            "inside": False,
            "in_obstacle": False,
        }  # fmt: skip
        if w.touchdown is not None and k not in lost:
            lat, lon = w.touchdown
            z = complex(frame.to_complex(np.array([lat]), np.array([lon]))[0])
            entry["touchdown"] = {
                "lat_deg": _r(lat, 7), "lon_deg": _r(lon, 7), "x_m": _r(z.real, 3),
                "y_m": _r(z.imag, 3), "t_s": _r(w.touchdown_t_s, 3),
            }  # fmt: skip
            # inside its area and in no obstacle: a touchdown in an obstacle is not inside
            entry["in_obstacle"] = any(bool(o.winding_number([z])[0]) for o in obstacles)
            entry["inside"] = (bool(contours[int(assignment[k])].winding_number([z])[0])
                               and not entry["in_obstacle"])
            deployed.append((int(assignment[k]), z))
        units.append(entry)
    return units, deployed


def _spread(scn: Scenario, deployed: list[tuple[int, complex]]) -> dict[str, Any]:
    """Separation and uniformity of the touchdowns (hex ratio and coverage per area, averaged)."""
    keys = ("min_separation_m", "nn_mean_m", "nn_cv", "hex_ratio", "coverage_fraction",
            "cvt_ratio")
    if len(deployed) < 2:
        return dict.fromkeys(keys)
    zd = np.array([z for _, z in deployed], complex)
    area_of = np.array([a for a, _ in deployed])
    nn_mean, nn_cv = metrics.nn_stats(zd)
    ratios, cover, cvt = [], [], []
    holes = tuple(scn.obstacle_contours())
    rng = np.random.default_rng(scn.seed)  # the reference placement, the same for a seed
    n_of = np.bincount(scn.assignment(), minlength=len(scn.areas))
    for a, c in enumerate(scn.contours()):
        za = zd[area_of == a]
        if za.size >= 2:
            ratios.append(metrics.hex_ratio(c, za))
            cover.append(metrics.coverage_fraction(c, za))
            samples = metrics.area_samples(c, holes=holes)
            best = metrics.lloyd(samples, int(n_of[a]), rng)  # as many units as were released
            cvt.append(metrics.cvt_ratio(samples, za, best))
    return {
        "min_separation_m": _r(metrics.min_separation(zd), 3),
        "nn_mean_m": _r(nn_mean, 3),
        "nn_cv": _r(nn_cv),
        "hex_ratio": _r(float(np.mean(ratios))) if ratios else None,
        "coverage_fraction": _r(float(np.mean(cover))) if cover else None,
        "cvt_ratio": _r(float(np.mean(cvt))) if cvt else None,
    }


def _stage_switch(rec: Recorder, scn: Scenario) -> tuple[float, float]:
    """First time any unit's controller ran stage 2 (not the freeze), and the mean altitude then."""
    first = [(r.t_s, k) for k, r in rec.tracks if r.stage == 2]
    if not first:
        return math.nan, math.nan
    t = min(first)[0]
    half_tick = 0.5 / scn.controller.rate_hz  # sitl-mode agents tick at their own instants
    alts = [r.alt_m for _, r in rec.tracks if -1e-9 <= r.t_s - t < half_tick]
    return t, float(np.mean(alts)) if alts else math.nan




def network_events(scn: Scenario, rec: Recorder) -> list[dict[str, Any]]:
    """Per unit, ``network_lost`` when, airborne and having heard peers, it heard none for longer
    than ``peer_age_limit_s`` (a tick with ``peers_heard`` 0: the tick its agent began to hold the
    formation, docs/theory.md §17), and ``network_restored`` at the first tick it heard one again.
    Sim seconds, units 1-based; none for a swarm of one."""
    if scn.n_units < 2:
        return []
    by_unit: dict[int, list[TickRecord]] = {}
    for k, r in rec.tracks:
        by_unit.setdefault(k, []).append(r)
    out: list[dict[str, Any]] = []
    for k, rows in sorted(by_unit.items()):
        w = rec.watch[k]
        down_at = w.touchdown_t_s if w.touchdown is not None else math.inf
        heard_before = lost = False
        for r in sorted(rows, key=lambda r: r.t_s):
            if r.t_s >= down_at:
                break
            if r.alt_m <= LANDED_ALT_M:
                continue
            if not lost and heard_before and r.peers_heard == 0:
                lost = True
                out.append({"t_s": round(r.t_s, 3), "unit": k + 1, "event": "network_lost"})
            elif lost and r.peers_heard > 0:
                lost = False
                out.append({"t_s": round(r.t_s, 3), "unit": k + 1, "event": "network_restored"})
            heard_before = heard_before or r.peers_heard > 0
    return out


def merge_events(
    network: list[dict[str, Any]], processes: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """Every event by time, each with ``t_s``, ``unit`` and ``event``: a process event (``sitl-3``
    died) names the unit its process serves, None for the swarm-wide ones (hub, bus, radio host)."""
    def unit_of(process: str) -> int | None:
        kind, _, n = process.rpartition("-")
        return int(n) if kind in ("sitl", "agent") and n.isdigit() else None

    procs = [{**e, "unit": unit_of(str(e.get("process", "")))} for e in processes]
    return sorted([*procs, *network], key=lambda e: e["t_s"])


def hand_flown(events: Sequence[dict[str, Any]], unit: int) -> list[dict[str, Any]]:
    """The spans in which a ground station flew ``unit`` (docs/architecture.md, "A hand on one
    glider"): ``from_s``, ``to_s`` (None: to the end), the station's system id and its modes."""
    spans: list[dict[str, Any]] = []
    for e in events:
        if e.get("unit") != unit or e["event"] not in ("hand_flown", "handed_back"):
            continue
        open_span = spans[-1] if spans and spans[-1]["to_s"] is None else None
        if e["event"] == "handed_back":
            if open_span is not None:
                open_span["to_s"] = e["t_s"]
        elif open_span is None:
            spans.append({"from_s": e["t_s"], "to_s": None, "by": e["by"], "modes": [e["mode"]]})
        else:
            open_span["modes"].append(e["mode"])
    return spans


def network_summary(events: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """How many units lost the swarm network, when the first did, and how many heard it again
    (their last network event a restore); None if none lost it."""
    last: dict[int, str] = {}
    first = math.inf
    for e in events:
        if e["event"] == "network_lost":
            first = min(first, e["t_s"])
        if e["event"] in ("network_lost", "network_restored"):
            last[e["unit"]] = e["event"]
    if not last:
        return None
    restored = sum(v == "network_restored" for v in last.values())
    return {"units": len(last), "first_t_s": first, "restored": restored}


def stage_switches(rec: Recorder) -> list[dict[str, Any] | None]:
    """Per unit, when its agent switched to stage 2 and by which rule (docs/theory.md §9: evidence,
    heard, fallback); None for a unit that never switched."""
    out: list[dict[str, Any] | None] = [None] * rec.n
    for k, r in sorted(rec.tracks, key=lambda kr: kr[1].t_s):
        if r.switched_by and out[k] is None:
            out[k] = {"t_s": round(r.t_s, 3), "by": r.switched_by}
    return out


def sum_counts(counts: Iterable[dict[str, int] | None]) -> dict[str, int] | None:
    """Counters by kind summed over processes; None if any process left none (it died unwritten)."""
    total: dict[str, int] = {}
    for c in counts:
        if c is None:
            return None
        for k, v in c.items():
            total[k] = total.get(k, 0) + v
    return total


def lost_units(rec: Recorder, dead: set[int]) -> list[int]:
    """Units without a touchdown, or whose vehicle died (a dead SITL's last report is no landing)."""
    return sorted(k for k, w in enumerate(rec.watch) if w.touchdown is None or k in dead)


def keeping_up(rec: Recorder, scn: Scenario, radio_s: float | None) -> dict[str, float | None]:
    """Did this machine keep up with the speedup? ``agent_tick_ratio``: controller ticks made ÷
    ticks due over each unit's flight (the worst unit); ``radio_tx_ratio``: radio packets sent in
    the radio host's ``radio_s`` of sim time ÷ due (one per ``RADIO_PERIOD_S``, the worst unit;
    None without the radio host's counters). Below ``KEEP_UP_RATIO`` the processes ran late and
    the outcome no longer matches fast mode's: lower the speedup."""
    dt = 1.0 / scn.controller.rate_hz
    ticks: dict[int, list[float]] = {}
    for k, r in rec.tracks:
        ticks.setdefault(k, []).append(r.t_s)
    agent = [len(t) / ((max(t) - min(t)) / dt + 1) for t in ticks.values() if len(t) > 1]
    radio = None
    if radio_s is not None and radio_s > 0:
        radio = round(float((rec.can_log.radio_tx / max(radio_s / RADIO_PERIOD_S, 1.0)).min()), 3)
    return {"agent_tick_ratio": round(min(agent), 3) if agent else None, "radio_tx_ratio": radio}
