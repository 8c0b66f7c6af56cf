"""What a run leaves in its directory and on the screen: ``outcome.json``, ``tracks.csv`` (or
``.parquet``), ``plot.png``, the one-screen summary and the progress bar (both modes).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from swarmlink.adapters.contracts import TRACK_COLUMNS, write_json
from swarmlink.run.pictures import draw_all
from swarmlink.run.recording import Recorder
from swarmlink.run.scoring import KEEP_UP_RATIO, network_summary
from swarmlink.scenario import Scenario, TrackFormat

OUTPUT_FILES = (
    "outcome.json", "tracks.csv", "tracks.parquet", "plot.png", "timeline.png", "animation.mp4",
    "animation.gif", "flight.tlog", "can.blf", "hub.json", "radio.json",
)  # fmt: skip


class Progress:
    """The run's progress bar on stderr: sim seconds of the time limit, units landed."""

    def __init__(self, scn: Scenario, enabled: bool):
        self.n_units = scn.n_units
        self.bar = tqdm(
            total=round(scn.time_limit_s), unit="sim s", disable=not enabled, file=sys.stderr
        )

    def __call__(self, t_s: float, landed: int) -> None:
        self.bar.n = min(round(t_s), self.bar.total)
        self.bar.set_postfix_str(f"landed {landed}/{self.n_units}", refresh=False)
        self.bar.update(0)

    def close(self) -> None:
        self.bar.close()


def write_outputs(scn: Scenario, rec: Recorder, result: dict[str, Any], out_dir: Path) -> None:
    """outcome.json first (what was recorded is safe), then the tracks and the pictures."""
    write_json(out_dir / "outcome.json", result, indent=2)
    write_tracks(scn, rec, out_dir)
    draw_all(scn, rec.tracks, result, out_dir)


def write_tracks(scn: Scenario, rec: Recorder, out_dir: Path) -> Path:
    """Every unit's ticks, sorted by time then unit (:data:`TRACK_COLUMNS`)."""
    rows = sorted(rec.tracks, key=lambda kr: (round(kr[1].t_s, 6), kr[0]))
    data = []
    if rows:
        z = np.array([r.z for _, r in rows])
        lat, lon, _ = scn.origin.to_geodetic(z.real, z.imag, np.zeros(z.size))
        data = [
            [round(r.t_s, 3), k + 1, round(float(lat[n]), 7), round(float(lon[n]), 7),
             round(r.alt_m, 2), round(r.z.real, 2), round(r.z.imag, 2), round(r.v.real, 2),
             round(r.v.imag, 2), int(r.stage), str(r.setpoint), round(r.z_ref.real, 2),
             round(r.z_ref.imag, 2), r.peers_known, r.peers_heard]
            for n, (k, r) in enumerate(rows)
        ]  # fmt: skip
    if scn.outputs.tracks == TrackFormat.PARQUET:
        import pandas as pd  # optional (swarmlink[parquet]): only parquet tracks need it

        path = out_dir / "tracks.parquet"
        pd.DataFrame(data, columns=list(TRACK_COLUMNS)).to_parquet(path)
        return path
    path = out_dir / "tracks.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRACK_COLUMNS)
        w.writerows(data)
    return path


def _release_text(scn: Scenario) -> str:
    alt = scn.release_altitudes_m()
    if alt.min() == alt.max():
        return f"{alt.min():g} m"
    shared = "" if scn.units.layers is None else f" ({len(np.unique(alt))} shared)"
    return f"{alt.min():g}–{alt.max():g} m, layers {scn.units.layer_m:g} m apart{shared}"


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
        f"{bound_text} (released at {_release_text(scn)})",
        f"  radio: packet delivery {m['packet_delivery_ratio']} ({m['packets_delivered']} relayed, "
        f"{m['packets_dropped']} dropped), energy {m['radio_energy_mJ']} mJ",
        f"  sim time {m['duration_s']} s; files: {' '.join(_files(out_dir))}",
    ]
    if result.get("interrupted_at_s") is not None:
        lines.append(
            f"  INTERRUPTED at t = {result['interrupted_at_s']} s "
            f"({result.get('interrupted_by', 'SIGINT')}): what was recorded is written and "
            "scored; units still in the air count as lost"
        )
    for p in result.get("problems", []):
        ids = ", ".join(map(str, p["units"][:12])) + (", ..." if p["count"] > 12 else "")
        lines.append(f"  PROBLEM: {p['text']} (units {ids})")
    if not result.get("problems"):
        lines.append("  problems: none")
    for w in result.get("warnings", []):
        lines.append(f"  WARNING: {w}")
    net = network_summary(result.get("events", []))
    if net is not None:
        again = ("every one heard it again" if net["restored"] == net["units"] else
                 f"{net['restored']} heard it again" if net["restored"] else "none heard it again")
        lines.append(
            f"  WARNING: the swarm network was lost by {net['units']} of {scn.n_units} units, the "
            f"first at t = {net['first_t_s']} s; {again} (they held the formation meanwhile; "
            "outcome.json events)"
        )
    for u in result.get("units", []):
        for span in u.get("hand_flown", []):
            until = "the end" if span["to_s"] is None else f"t = {span['to_s']} s"
            lines.append(
                f"  WARNING: unit {u['id']} was flown by ground station {span['by']} "
                f"({', '.join(span['modes'])}) from t = {span['from_s']} s to {until}, out of "
                "swarm control (outcome.json units[].hand_flown)"
            )
    lines += _sitl_lines(result.get("sitl"))
    return "\n".join(lines)


def _sitl_lines(sitl: dict[str, Any] | None) -> list[str]:
    if not sitl:
        return []
    ratios = [sitl.get("agent_tick_ratio"), sitl.get("radio_tx_ratio")]
    lines = [
        f"  sitl: speedup {sitl['speedup']}, real-time factor {sitl['real_time_factor']}, "
        f"agent ticks {ratios[0]}, radio packets {ratios[1]} of those due"
    ]
    if any(r is not None and r < KEEP_UP_RATIO for r in ratios):
        lines.append(
            f"  WARNING: this machine did not keep up at speedup {sitl['speedup']} (ratios below "
            f"{KEEP_UP_RATIO}); the outcome is not comparable with fast mode's: lower --speedup"
        )
    return lines
