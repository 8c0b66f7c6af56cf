"""A run's pictures: ``plot.png`` (the area from above: paths, reference points, touchdowns with
unit ids), ``timeline.png`` (altitude, stage and peers known per unit over time) and, with
``[outputs] animation = true``, the swarm over the area as a film (MP4 with ffmpeg, GIF with
Pillow otherwise) with the radio links the medium delivered at each moment.

Everything is drawn from what the run recorded (its tracks, its CAN log, its outcome), so both
modes give the same pictures.
"""

from __future__ import annotations

import math
import shutil
from collections import defaultdict
from pathlib import Path
from typing import Any

import can
import numpy as np
from matplotlib import colormaps
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from swarmlink.adapters.can import decode
from swarmlink.adapters.contracts import TickRecord
from swarmlink.errors import ProtocolError
from swarmlink.laws.formation import Stage
from swarmlink.parts.agent.config import guarded_areas
from swarmlink.reproduce.plots import draw_areas
from swarmlink.scenario import Scenario

ANIMATION_FRAMES_MAX = 240  # a film of at most this many frames, whatever the run's length
ANIMATION_FPS = 12
LINK_WINDOW_S = 1.0  # a link is drawn while the medium's latest verdict on it is this fresh


def title(scn: Scenario, result: dict[str, Any]) -> str:
    """Name, mode, seed, then the outcome in plain words."""
    m = result["metrics"]
    pdr = m["packet_delivery_ratio"]
    delivery = "packet delivery unknown" if pdr is None else f"packet delivery {pdr:.0%}"
    hexr = m["hex_ratio"]
    spread = "" if hexr is None else f", hex ratio {hexr:.2f}"
    return (f"{scn.name} · {scn.mode} mode · seed {scn.seed}\n"
            f"{m['units_deployed']} of {scn.n_units} deployed, {m['inside_fraction']:.0%} inside"
            f"{spread}, {delivery}")


def _by_unit(tracks: list[tuple[int, TickRecord]]) -> dict[int, list[TickRecord]]:
    out: dict[int, list[TickRecord]] = defaultdict(list)
    for k, r in sorted(tracks, key=lambda kr: (kr[0], kr[1].t_s)):
        out[k].append(r)
    return dict(out)


def _colour(k: int, n: int) -> tuple[float, ...]:
    cmap = colormaps["tab20" if n > 10 else "tab10"]
    return cmap(k % cmap.N)


def _area_axes(ax: Axes, scn: Scenario) -> None:
    draw_areas(
        ax, scn.contours(), scn.obstacle_contours(),
        [a.circle for a in guarded_areas(scn.formation_areas(), scn.controller.guard_m)],
    )
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def plot(scn: Scenario, tracks: list[tuple[int, TickRecord]], result: dict[str, Any],
         path: Path) -> Path:
    """From above: each unit's path (thin) and reference point (dashed) in its own colour, its
    stage switch, its touchdown with its id; what went wrong in red."""
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    _area_axes(ax, scn)
    by_unit = _by_unit(tracks)
    for k, recs in by_unit.items():
        c = _colour(k, scn.n_units)
        z = np.array([r.z for r in recs])
        zr = np.array([r.z_ref for r in recs])
        first = k == min(by_unit)
        ax.plot(z.real, z.imag, lw=0.4, color=c, alpha=0.35,
                label="glider paths" if first else None)
        ax.plot(zr.real, zr.imag, lw=1.0, ls="--", color=c, alpha=0.9,
                label="reference points" if first else None)
        at = [r for r in recs if r.stage == Stage.FORMATION][:1]
        if at:
            ax.plot(at[0].z.real, at[0].z.imag, "o", color=c, mec="black", ms=4, mew=0.5,
                    label="stage switch" if first else None)
    z0 = scn.release_positions()
    ax.plot(z0.real, z0.imag, "x", color="tab:blue", ms=6, label="release")
    _touchdowns(ax, result["units"])
    ax.set_title(title(scn, result), fontsize=10)
    ax.legend(fontsize=7, loc="best")
    fig.savefig(path, dpi=110)
    return path


def _touchdowns(ax: Axes, units: list[dict[str, Any]]) -> None:
    first_in = first_out = first_lost = True
    for u in units:
        td = u["touchdown"]
        if td is None:
            if u["lost"]:
                ax.plot(u["release"]["x_m"], u["release"]["y_m"], "+", color="tab:red", ms=12,
                        mew=2, label="lost unit (released here)" if first_lost else None)
                first_lost = False
            continue
        x, y = td["x_m"], td["y_m"]
        if u["inside"]:
            ax.plot(x, y, "o", color="black", ms=5, label="touchdown (inside)" if first_in else None)
            first_in = False
        else:
            ax.plot(x, y, "o", mfc="none", mec="tab:red", ms=8, mew=2,
                    label="touchdown (outside)" if first_out else None)
            first_out = False
        ax.annotate(str(u["id"]), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=7)


def timeline(scn: Scenario, tracks: list[tuple[int, TickRecord]], result: dict[str, Any],
             path: Path) -> Path:
    """Per unit over time: altitude, stage, peers known; the first stage switch and the first
    freeze marked, as are network losses and hand-flown spans."""
    fig = Figure(figsize=(9, 8), layout="constrained")
    ax_alt, ax_stage, ax_peers = fig.subplots(3, 1, sharex=True,
                                              gridspec_kw={"height_ratios": [3, 2, 2]})
    by_unit = _by_unit(tracks)
    n = scn.n_units
    for k, recs in by_unit.items():
        t = np.array([r.t_s for r in recs])
        c = _colour(k, n)
        ax_alt.plot(t, [r.alt_m for r in recs], lw=0.8, color=c, label=f"unit {k + 1}")
        ax_peers.plot(t, [r.peers_known for r in recs], lw=0.8, color=c, drawstyle="steps-post")
    # stage: one row per unit, coloured by stage (1 gather, 2 formation, 3 frozen)
    t_end = max((recs[-1].t_s for recs in by_unit.values()), default=0.0)
    stage_colour = {Stage.COHESIVE: "tab:blue", Stage.FORMATION: "tab:orange",
                    Stage.FROZEN: "tab:green"}
    for k, recs in by_unit.items():
        start = recs[0].t_s
        for a, b in zip(recs, [*recs[1:], None], strict=True):
            end = b.t_s if b is not None else t_end
            if b is None or b.stage != a.stage:
                ax_stage.broken_barh([(start, max(end - start, 1e-3))], (k + 0.6, 0.8),
                                     color=stage_colour.get(Stage(a.stage), "grey"))
                start = end
    for stage, c in stage_colour.items():
        ax_stage.plot([], [], color=c, lw=6, label=f"stage {int(stage)} ({stage.name.lower()})")
    m = result["metrics"]
    marks = [(m.get("stage_switch_t_s"), "stage switch", "tab:red")]
    frozen = [r.t_s for _, r in tracks if r.stage == Stage.FROZEN]
    marks.append((min(frozen) if frozen else None, "freeze", "tab:green"))
    for ax in (ax_alt, ax_stage, ax_peers):
        for t_mark, label, c in marks:
            if t_mark is not None:
                ax.axvline(t_mark, color=c, ls=":", lw=1.2, label=label if ax is ax_alt else None)
    for e in result.get("events", []):
        if e["event"] == "network_lost" and e.get("unit"):
            ax_stage.plot(e["t_s"], e["unit"], "v", color="black", ms=5)
    for u in result["units"]:
        for span in u.get("hand_flown", []):
            end = span["to_s"] if span["to_s"] is not None else t_end
            ax_stage.broken_barh([(span["from_s"], end - span["from_s"])],
                                 (u["id"] - 0.4, 0.8), facecolor="none", edgecolor="black",
                                 hatch="///", lw=0.8)
    ax_alt.set_ylabel("altitude above ground [m]")
    ax_alt.set_title(title(scn, result), fontsize=10)
    if ax_alt.get_legend_handles_labels()[0]:  # none when stopped before any unit ticked
        ax_alt.legend(fontsize=6, ncol=max(1, math.ceil(n / 12)), loc="upper right")
    ax_stage.set_ylabel("unit")
    ax_stage.set_ylim(0.4, n + 0.6)
    ax_stage.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax_stage.legend(fontsize=7, loc="upper right")
    ax_stage.set_title("stage per unit (▼ network lost, hatched: flown by a ground station)",
                       fontsize=8)
    ax_peers.set_ylabel("peers known")
    ax_peers.set_xlabel("sim time [s]")
    for ax in (ax_alt, ax_stage, ax_peers):
        ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)
    return path


def links_from_can_log(path: Path) -> list[tuple[float, int, int]]:
    """(t_s, transmitter, receiver) of every data packet the medium reported delivered, from a
    run's CAN log; frames that do not decode are skipped (the log stays a log)."""
    out = []
    if not path.exists():
        return out
    for msg in can.LogReader(str(path)):
        try:
            f = decode(msg)
        except ProtocolError:
            continue
        if f.name == "RADIO_RSSI" and f["kind"] == "data" and f["delivered"] == "delivered":
            out.append((float(msg.timestamp), int(f["transmitter"]), int(f["receiver"])))
    return out


def animation_writer() -> tuple[str, Any]:
    """MP4 when ffmpeg is on the PATH, else a GIF with Pillow: (file suffix, writer)."""
    if shutil.which("ffmpeg") is not None and FFMpegWriter.isAvailable():
        return ".mp4", FFMpegWriter(fps=ANIMATION_FPS, bitrate=1800)
    return ".gif", PillowWriter(fps=ANIMATION_FPS)


def animate(scn: Scenario, tracks: list[tuple[int, TickRecord]], result: dict[str, Any],
            can_log: Path, out_dir: Path, frames_max: int = ANIMATION_FRAMES_MAX) -> Path:
    """The swarm over the area: gliders (dots with ids), reference points (crosses) and the radio
    links delivered in the last ``LINK_WINDOW_S``, in at most ``frames_max`` frames."""
    by_unit = _by_unit(tracks)
    times = np.array(sorted({round(r.t_s, 6) for _, r in tracks}))
    if times.size == 0:
        raise ValueError("no tracks to animate")
    frames = times[:: max(1, math.ceil(times.size / frames_max))]
    links = links_from_can_log(can_log)
    link_t = np.array([t for t, _, _ in links])
    fig = Figure(figsize=(7, 7))  # a fixed layout: a constrained one draws every frame twice
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.92)
    ax = fig.add_subplot(1, 1, 1)
    _area_axes(ax, scn)
    everywhere = np.concatenate([np.array([r.z for recs in by_unit.values() for r in recs]),
                                 *(c.z for c in scn.contours())])
    lo, hi = everywhere.real.min(), everywhere.real.max()
    bottom, top = everywhere.imag.min(), everywhere.imag.max()
    half = max(hi - lo, top - bottom) / 2 + 50.0  # a square view, so the aspect stays 1
    cx, cy = (lo + hi) / 2, (bottom + top) / 2
    ax.set_adjustable("box")
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    units = sorted(by_unit)
    colours = [_colour(k, scn.n_units) for k in units]
    gliders = ax.scatter([0] * len(units), [0] * len(units), s=18, c=colours, zorder=3,
                         label="gliders")
    refs = ax.scatter([0] * len(units), [0] * len(units), s=24, marker="x", c=colours, zorder=3,
                      label="reference points")
    labels = [ax.text(0, 0, str(k + 1), fontsize=6) for k in units]
    (link_lines,) = ax.plot([], [], lw=0.4, color="tab:purple", alpha=0.5,
                            label="radio links delivered")
    clock = ax.set_title("")
    ax.legend(fontsize=7, loc="upper right")
    heading = title(scn, result).splitlines()[0]
    index = {k: np.array([r.t_s for r in by_unit[k]]) for k in units}
    no_links = "" if links else " (no CAN log: links not drawn)"

    def at(k: int, t: float) -> TickRecord:
        i = int(np.searchsorted(index[k], t, side="right")) - 1
        return by_unit[k][max(i, 0)]

    def draw(t: float) -> list:
        now = {k: at(k, t) for k in units}
        z = np.array([now[k].z for k in units])
        zr = np.array([now[k].z_ref for k in units])
        gliders.set_offsets(np.c_[z.real, z.imag])
        refs.set_offsets(np.c_[zr.real, zr.imag])
        for lab, zi in zip(labels, z, strict=True):
            lab.set_position((zi.real + 4, zi.imag + 4))
        lo, hi = np.searchsorted(link_t, [t - LINK_WINDOW_S, t], side="right")
        xs: list[float] = []
        ys: list[float] = []
        for _, tx, rx in links[lo:hi]:
            a, b = tx - 1, rx - 1
            if a in now and b in now:
                xs += [now[a].z.real, now[b].z.real, math.nan]
                ys += [now[a].z.imag, now[b].z.imag, math.nan]
        link_lines.set_data(xs, ys)
        clock.set_text(f"{heading}\nt = {t:.0f} s{no_links}")
        clock.set_fontsize(9)
        return [gliders, refs, link_lines, clock, *labels]

    suffix, writer = animation_writer()
    path = out_dir / f"animation{suffix}"
    FuncAnimation(fig, draw, frames=list(frames), blit=False).save(str(path), writer=writer)
    return path


def draw_all(scn: Scenario, tracks: list[tuple[int, TickRecord]], result: dict[str, Any],
             out_dir: Path) -> list[Path]:
    """Every picture the scenario's ``[outputs]`` asks for; the film's links come from the run's
    CAN log (both modes write it to ``out_dir/can.blf``)."""
    out = []
    if scn.outputs.plot:
        out.append(plot(scn, tracks, result, out_dir / "plot.png"))
        out.append(timeline(scn, tracks, result, out_dir / "timeline.png"))
    if scn.outputs.animation and tracks:
        out.append(animate(scn, tracks, result, out_dir / "can.blf", out_dir))
    return out

