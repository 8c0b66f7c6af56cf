"""`swarmlink run`: build a scenario's parts, run them (fast or sitl), record, score, summarise.

Outputs in the run directory: ``outcome.json`` (resolved scenario, per-unit release/touchdown,
metrics, versions — byte-identical for the same scenario and seed in fast mode), ``tracks.csv``
(or ``.parquet``), ``flight.tlog``, ``can.blf``, ``plot.png``, and a one-screen summary on stdout.
"""

from __future__ import annotations

import csv
import json
import math
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from swarmlink.hub import delivery_ratio
from swarmlink.laws import analysis, metrics
from swarmlink.parts.vehicle.fdm import sink_rate_m_s
from swarmlink.scenario import Scenario
from swarmlink.swarm import FastSwarm, Progress, Recorder, lost_units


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


def release_altitude_bound_m(scn: Scenario) -> float:
    """The glider form of Prop 4.3.5 with the corrected t_m, per area; the largest.

    t_m uses the reference-point dynamics (the thesis' point mass) from the release pattern; the
    sink rate is the vehicle's at its airspeed (minisgs table, README), so h > w·t_m; NaN (null)
    for an aircraft whose sink rate we have not measured.
    """
    sink = sink_rate_m_s(scn.units.aircraft, scn.units.airspeed_m_s)
    if not math.isfinite(sink):
        return math.nan
    z0 = scn.release_positions()
    assignment = scn.assignment()
    worst = 0.0
    for a, area in enumerate(scn.formation_areas()):
        zz = z0[assignment == a]
        if zz.size < 2 or not area.params.two_stage:
            continue
        try:
            b = analysis.convergence_from_release(zz, area)
        except ValueError:
            return math.nan  # the X-swarm hypothesis fails for this release: no bound
        centre, r = area.circle
        t_m = max(
            b.corrected_s, float(np.max(np.abs(zz - centre)) - r) / scn.controller.ref_speed_max_m_s
        )
        worst = max(worst, analysis.release_altitude_glider(t_m, sink))
    return worst


#: sitl mode kept up when at least this share of the controller ticks and radio packets due were made
KEEP_UP_RATIO = 0.9


def outcome(
    scn: Scenario,
    rec: Recorder,
    hub_delivered: np.ndarray,
    hub_dropped: np.ndarray,
    duration_s: float,
    lost: list[int],
    interrupted: bool = False,
) -> dict[str, Any]:
    """The scored run. ``interrupted`` (Ctrl-C): the run stopped at ``duration_s`` as a time limit
    would stop it, so units still in the air have no touchdown and count as lost; the outcome
    says so with ``interrupted_at_s``."""
    frame = scn.origin
    z0 = scn.release_positions()
    assignment = scn.assignment()
    contours = scn.contours()
    units = []
    deployed = []
    inside_flags = []
    for k, w in enumerate(rec.watch):
        rel_lat, rel_lon, _ = frame.to_geodetic(z0[k].real, z0[k].imag, 0.0)
        entry: dict[str, Any] = {
            "id": k + 1,
            "area": scn.areas[int(assignment[k])].name,
            "release": {
                "lat_deg": _r(float(rel_lat), 7),
                "lon_deg": _r(float(rel_lon), 7),
                "x_m": _r(z0[k].real, 3),
                "y_m": _r(z0[k].imag, 3),
                "alt_m": scn.units.alt_m,
            },
            "lost": k in lost,
        }
        if w.touchdown is not None and k not in lost:
            z = complex(frame.to_complex(np.array([w.touchdown[0]]), np.array([w.touchdown[1]]))[0])
            inside = bool(contours[int(assignment[k])].winding_number([z])[0])
            entry["touchdown"] = {
                "lat_deg": _r(w.touchdown[0], 7),
                "lon_deg": _r(w.touchdown[1], 7),
                "x_m": _r(z.real, 3),
                "y_m": _r(z.imag, 3),
                "t_s": _r(w.touchdown_t_s, 3),
            }
            entry["inside"] = inside
            deployed.append(z)
            inside_flags.append(inside)
        else:
            entry["touchdown"] = None
            entry["inside"] = False
        units.append(entry)
    zd = np.array(deployed, complex)
    m: dict[str, Any] = {"units_deployed": int(zd.size), "units_lost": len(lost)}
    m["inside_fraction"] = _r(float(np.mean(inside_flags)) if inside_flags else 0.0)
    if zd.size >= 2:
        m["min_separation_m"] = _r(metrics.min_separation(zd), 3)
        nn_mean, nn_cv = metrics.nn_stats(zd)
        m["nn_mean_m"], m["nn_cv"] = _r(nn_mean, 3), _r(nn_cv)
        area_of = assignment[
            [k for k in range(len(rec.watch)) if units[k]["touchdown"] is not None]
        ]
        ratios, cover = [], []
        for a, c in enumerate(contours):
            za = zd[area_of == a]
            if za.size >= 2:
                ratios.append(metrics.hex_ratio(c, za))
                cover.append(metrics.coverage_fraction(c, za))
        m["hex_ratio"] = _r(float(np.mean(ratios))) if ratios else None
        m["coverage_fraction"] = _r(float(np.mean(cover))) if cover else None
    else:
        m.update(
            min_separation_m=None,
            nn_mean_m=None,
            nn_cv=None,
            hex_ratio=None,
            coverage_fraction=None,
        )
    switch = _stage_switch(rec, scn)
    m["stage_switch_t_s"], m["stage_switch_alt_m"] = _r(switch[0], 3), _r(switch[1], 3)
    m["release_altitude_bound_m"] = _r(release_altitude_bound_m(scn), 3)
    m["duration_s"] = _r(duration_s, 3)
    m["packet_delivery_ratio"] = _r(delivery_ratio(hub_delivered, hub_dropped))
    m["packets_delivered"], m["packets_dropped"] = int(hub_delivered.sum()), int(hub_dropped.sum())
    m["radio_energy_mJ"] = _r(float(rec.can_log.energy_mJ.sum()), 3)
    result = {"scenario": scn.to_dict(), "units": units, "metrics": m, "versions": _versions()}
    if interrupted:
        result["interrupted_at_s"] = _r(duration_s, 3)
    return result


def _stage_switch(rec: Recorder, scn: Scenario) -> tuple[float, float]:
    """First time any unit's controller ran stage 2 (not the freeze), and the mean altitude then."""
    first = [(r.t_s, k) for k, r in rec.tracks if r.stage == 2]
    if not first:
        return math.nan, math.nan
    t = min(first)[0]
    half_tick = 0.5 / scn.controller.rate_hz  # sitl-mode agents tick at their own instants
    alts = [r.alt_m for _, r in rec.tracks if -1e-9 <= r.t_s - t < half_tick]
    return t, float(np.mean(alts)) if alts else math.nan


def write_tracks(scn: Scenario, rec: Recorder, out_dir: Path) -> Path:
    frame = scn.origin
    rows = sorted(rec.tracks, key=lambda kr: (round(kr[1].t_s, 6), kr[0]))
    cols = [
        "t",
        "unit",
        "lat",
        "lon",
        "alt",
        "x",
        "y",
        "vx",
        "vy",
        "stage",
        "setpoint",
        "ref_x",
        "ref_y",
    ]
    data = []
    if rows:
        z = np.array([r.z for _, r in rows])
        lat, lon, _ = frame.to_geodetic(z.real, z.imag, np.zeros(z.size))
        for n, (k, r) in enumerate(rows):
            data.append(
                [
                    round(r.t_s, 3),
                    k + 1,
                    round(float(lat[n]), 7),
                    round(float(lon[n]), 7),
                    round(r.alt_m, 2),
                    round(r.z.real, 2),
                    round(r.z.imag, 2),
                    round(r.v.real, 2),
                    round(r.v.imag, 2),
                    r.stage,
                    r.setpoint,
                    round(r.z_ref.real, 2),
                    round(r.z_ref.imag, 2),
                ]
            )
    if scn.outputs.tracks == "parquet":
        import pandas as pd  # optional: only for parquet tracks

        path = out_dir / "tracks.parquet"
        pd.DataFrame(data, columns=cols).to_parquet(path)
        return path
    path = out_dir / "tracks.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(data)
    return path


def plot(scn: Scenario, rec: Recorder, result: dict[str, Any], out_dir: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from swarmlink.reproduce.plots import draw_areas

    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    draw_areas(
        ax, scn.contours(), scn.obstacle_contours(), [a.circle for a in scn.formation_areas()]
    )
    by_unit: dict[int, list] = {}
    for k, r in rec.tracks:
        by_unit.setdefault(k, []).append(r)
    for k, recs in sorted(by_unit.items()):
        z = np.array([r.z for r in recs])
        ax.plot(
            z.real,
            z.imag,
            lw=0.6,
            color="tab:blue",
            alpha=0.6,
            label="glider paths" if k == 0 else None,
        )
        zr = np.array([r.z_ref for r in recs])
        ax.plot(
            zr.real,
            zr.imag,
            lw=0.8,
            ls="--",
            color="tab:orange",
            alpha=0.8,
            label="reference points" if k == 0 else None,
        )
        at = [r for r in recs if r.stage == 2][:1]  # where this unit's controller entered stage 2
        if at:
            ax.plot(
                at[0].z.real,
                at[0].z.imag,
                "o",
                color="tab:red",
                ms=4,
                label="stage switch" if k == 0 else None,
            )
    z0 = scn.release_positions()
    ax.plot(z0.real, z0.imag, "x", color="tab:blue", ms=7, label="release")
    td = [
        (u["touchdown"]["x_m"], u["touchdown"]["y_m"], u["inside"])
        for u in result["units"]
        if u["touchdown"]
    ]
    if td:
        x, y, ins = map(np.array, zip(*td, strict=True))
        ax.plot(x[ins], y[ins], "o", color="black", ms=6, label="touchdown (inside)")
        if (~ins).any():
            ax.plot(
                x[~ins],
                y[~ins],
                "o",
                mfc="none",
                mec="tab:red",
                ms=8,
                mew=2,
                label="touchdown (outside)",
            )
    lost = [u for u in result["units"] if u["lost"]]
    for k, u in enumerate(lost):
        ax.plot(
            u["release"]["x_m"],
            u["release"]["y_m"],
            "+",
            color="tab:red",
            ms=12,
            mew=2,
            label="lost unit (released here)" if k == 0 else None,
        )
    m = result["metrics"]
    ax.set_title(
        f"{scn.name}: {m['units_deployed']} deployed, inside {m['inside_fraction']:.0%}, "
        f"hex ratio {m['hex_ratio']}, PDR {m['packet_delivery_ratio']}"
    )
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    path = out_dir / "plot.png"
    fig.savefig(path, dpi=110)
    return path


OUTPUT_FILES = (
    "outcome.json", "tracks.csv", "tracks.parquet", "plot.png", "flight.tlog", "can.blf",
    "hub.json", "radio.json",
)  # fmt: skip


def _files(out_dir: Path) -> list[str]:
    """The run's outputs that are there (scenario ``outputs`` switch some off; sitl adds two)."""
    return [name for name in OUTPUT_FILES if (out_dir / name).exists()]


def summary(scn: Scenario, result: dict[str, Any], out_dir: Path, mode: str) -> str:
    m = result["metrics"]
    bound = m["release_altitude_bound_m"]
    bound_text = f"{bound} m" if bound is not None else "none (README: release_altitude_bound_m)"
    lines = [
        f"swarmlink run: {scn.name} ({mode} mode, seed {scn.seed}) -> {out_dir}",
        f"  units: {scn.n_units} released, {m['units_deployed']} deployed, {m['units_lost']} lost",
        f"  inside fraction {m['inside_fraction']}, min separation {m['min_separation_m']} m "
        f"(d_0 {scn.controller.d_0_m} m), hex ratio {m['hex_ratio']}, coverage {m['coverage_fraction']}",
        f"  stage switch at t = {m['stage_switch_t_s']} s, {m['stage_switch_alt_m']} m up; release bound "
        f"{bound_text} (released at {scn.units.alt_m} m)",
        f"  radio: packet delivery {m['packet_delivery_ratio']} ({m['packets_delivered']} relayed, "
        f"{m['packets_dropped']} dropped), energy {m['radio_energy_mJ']} mJ",
        f"  sim time {m['duration_s']} s; files: {' '.join(_files(out_dir))}",
    ]
    if result.get("interrupted_at_s") is not None:
        lines.append(
            f"  INTERRUPTED at t = {result['interrupted_at_s']} s (Ctrl-C): what was recorded is "
            "written and scored; units still in the air count as lost"
        )
    sitl = result.get("sitl")
    if sitl:
        ratios = [sitl.get("agent_tick_ratio"), sitl.get("radio_tx_ratio")]
        lines.append(
            f"  sitl: speedup {sitl['speedup']}, real-time factor {sitl['real_time_factor']}, "
            f"agent ticks {ratios[0]}, radio packets {ratios[1]} of those due"
        )
        if any(r is not None and r < KEEP_UP_RATIO for r in ratios):
            lines.append(
                f"  WARNING: this machine did not keep up at speedup {sitl['speedup']} (ratios "
                f"below {KEEP_UP_RATIO}); the outcome is not comparable with fast mode's: lower "
                "--speedup"
            )
    return "\n".join(lines)


def write_outputs(scn: Scenario, rec: Recorder, result: dict[str, Any], out_dir: Path) -> None:
    (out_dir / "outcome.json").write_text(json.dumps(result, indent=2, sort_keys=False) + "\n")
    write_tracks(scn, rec, out_dir)
    if scn.outputs.plot:
        plot(scn, rec, result, out_dir)


def run_fast(scn: Scenario, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    rec = Recorder(out_dir, scn)
    swarm = FastSwarm(scn, rec)
    bar = Progress(scn, progress)
    interrupted = False
    try:
        duration = swarm.run(bar)
    except KeyboardInterrupt:  # Ctrl-C: stop here; score and write what was recorded
        interrupted, duration = True, swarm.t_s
    finally:
        bar.close()
        rec.close()
    lost = lost_units(rec, swarm.dead)
    result = outcome(
        scn, rec, swarm.hub.delivered, swarm.hub.dropped, duration, lost, interrupted=interrupted
    )
    write_outputs(scn, rec, result, out_dir)
    return result


def run(scn: Scenario, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    if scn.mode == "sitl":
        from swarmlink.processes import run_sitl

        return run_sitl(scn, out_dir, progress=progress)
    return run_fast(scn, out_dir, progress=progress)
