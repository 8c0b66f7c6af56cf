"""What swarmlink's processes tell each other besides MAVLink and CAN: writer and reader in one place.

* the **ready line**: a child's first stdout line, ``PROGRAM key=value ...``, says it is up and
  where to reach it (``swarmlink-sitl sysid=1 udp=127.0.0.1:5760``);
* the **counters files** the hub and the radio host write when they stop (JSON);
* the **track rows**: an agent's per-tick records (``agent-N.csv``) and the columns of a run's
  ``tracks.csv``.

A reader never trusts what it reads: a malformed line or file is a :class:`ProtocolError` or
``None`` (a process killed before it wrote), never a half-read value.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import IO, Any

import numpy as np

from swarmlink.errors import ProtocolError


# --- the ready line -------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReadyLine:
    """``PROGRAM key=value ...``: a process is up; the fields say where to reach it."""

    program: str
    fields: Mapping[str, str] = field(default_factory=dict)

    def __str__(self) -> str:
        return " ".join([self.program, *(f"{k}={v}" for k, v in self.fields.items())])

    @classmethod
    def parse(cls, text: str) -> ReadyLine:
        words = text.split()
        if not words or "=" in words[0]:
            raise ProtocolError(f"ready line {text!r}: expected 'PROGRAM key=value ...'")
        pairs = [w.partition("=") for w in words[1:]]
        if any(not k or not sep or not v for k, sep, v in pairs):
            raise ProtocolError(f"ready line {text!r}: every field after the program is key=value")
        return cls(words[0], {k: v for k, _, v in pairs})

    def __getitem__(self, key: str) -> str:
        try:
            return self.fields[key]
        except KeyError:
            raise ProtocolError(f"ready line '{self}': no field {key!r}") from None

    def address(self, key: str = "udp") -> tuple[str, int]:
        """A ``HOST:PORT`` field as (host, port)."""
        host, _, port = self[key].rpartition(":")
        if not host or not port.isdigit():
            raise ProtocolError(f"ready line '{self}': {key}={self[key]!r} is not HOST:PORT")
        return host, int(port)


def announce(program: str, **fields: object) -> ReadyLine:
    """Print this process's ready line on stdout, flushed: a parent waits for it."""
    line = ReadyLine(program, {k: str(v) for k, v in fields.items()})
    print(line, flush=True)
    return line


def write_json(path: Path, data: dict, indent: int | None = None) -> None:
    """Write whole or not at all: a process stopped mid-write must not leave half a file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=indent) + ("\n" if indent else ""))
    os.replace(tmp, path)


def read_rejections(path: Path) -> dict[str, int] | None:
    """What a process's ``--counters`` file says it refused, by kind; None if missing or bad."""
    data = _read_json(Path(path))
    return None if data is None else _rejected(data)


def read_control(path: Path) -> tuple[list[dict[str, Any]], int]:
    """A SITL's ``--counters`` file: who flew it when (``hand_flown`` / ``handed_back`` events of
    the vehicle's flight modes), and how many entries were unreadable; none if the file is
    missing, bad, or has no such list."""
    data = _read_json(Path(path))
    changes = [] if data is None else data.get("control", [])
    out, bad = [], 0
    for c in changes if isinstance(changes, list) else []:
        try:
            out.append({"t_s": float(c["t_s"]), "event": str(c["event"]), "mode": str(c["mode"]),
                        "by": int(c["by"])})
        except (KeyError, TypeError, ValueError):
            bad += 1  # the others still count; the caller says how many did not
    return out, bad


def _rejected(data: dict) -> dict[str, int] | None:
    rejected = data.get("rejected")
    if not isinstance(rejected, dict):
        return None
    try:
        return {str(k): int(v) for k, v in rejected.items()}
    except (TypeError, ValueError):
        return None


def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _matrix(value: object, shape: tuple[int, ...]) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    return arr if arr.shape == shape and np.all(np.isfinite(arr)) else None


# --- the counters files ---------------------------------------------------------------------------
def delivery_ratio(delivered: np.ndarray, dropped: np.ndarray) -> float:
    """Datagrams relayed ÷ relayed + dropped over every link; NaN before any traffic."""
    total = int(delivered.sum() + dropped.sum())
    return float(delivered.sum() / total) if total else math.nan


@dataclass(frozen=True)
class HubCounters:
    """The swarm network's per-link counts, source × destination."""

    delivered: np.ndarray
    dropped: np.ndarray
    unknown_datagrams: int = 0  # not from one of the run's agents
    bad_frames: int = 0  # CAN frames that did not decode
    foreign_datagrams: int = 0  # a unit's system id from another address than its agent's
    bad_signatures: int = 0  # signing on: unsigned, wrongly signed or replayed packets

    @property
    def packet_delivery_ratio(self) -> float:
        return delivery_ratio(self.delivered, self.dropped)

    def write(self, path: Path) -> None:
        write_json(Path(path), {
            "delivered": self.delivered.tolist(), "dropped": self.dropped.tolist(),
            "unknown_datagrams": self.unknown_datagrams, "bad_frames": self.bad_frames,
            "foreign_datagrams": self.foreign_datagrams, "bad_signatures": self.bad_signatures,
            "rejected": self.rejections(),  # what every process's counters file has
        })  # fmt: skip

    def rejections(self) -> dict[str, int]:
        return {"unknown_sender": self.unknown_datagrams, "foreign_address": self.foreign_datagrams,
                "bad_signature": self.bad_signatures, "bad_frames": self.bad_frames}

    @classmethod
    def read(cls, path: Path, n_units: int) -> HubCounters | None:
        """The counters of an ``n_units`` swarm, or None (missing, malformed, another N)."""
        data = _read_json(Path(path))
        if data is None:
            return None
        delivered = _matrix(data.get("delivered"), (n_units, n_units))
        dropped = _matrix(data.get("dropped"), (n_units, n_units))
        if delivered is None or dropped is None:
            return None
        return cls(delivered.astype(np.int64), dropped.astype(np.int64),
                   int(data.get("unknown_datagrams", 0)), int(data.get("bad_frames", 0)),
                   int(data.get("foreign_datagrams", 0)), int(data.get("bad_signatures", 0)))


@dataclass(frozen=True)
class RadioCounters:
    """The radio host's packets and energy per radio, and the sim seconds they span."""

    radio_tx: np.ndarray  # RADIO_TX frames sent per unit
    energy_mJ: np.ndarray  # latest RADIO_STATUS energy per unit
    sim_s: float
    rejected: dict[str, int] = field(default_factory=dict)  # frames it could not use, by kind

    def write(self, path: Path) -> None:
        write_json(Path(path), {"radio_tx": self.radio_tx.tolist(),
                                 "energy_mJ": self.energy_mJ.tolist(), "sim_s": self.sim_s,
                                 "rejected": self.rejected})

    @classmethod
    def read(cls, path: Path, n_units: int) -> RadioCounters | None:
        data = _read_json(Path(path))
        if data is None:
            return None
        tx = _matrix(data.get("radio_tx"), (n_units,))
        energy = _matrix(data.get("energy_mJ"), (n_units,))
        sim_s = data.get("sim_s")
        if tx is None or energy is None or not isinstance(sim_s, int | float):
            return None
        return cls(tx.astype(np.int64), energy, float(sim_s), _rejected(data) or {})


# --- the track rows -------------------------------------------------------------------------------
class SetpointKind(StrEnum):
    """What an agent sent its vehicle on a tick."""

    POSITION = "position"
    VELOCITY = "velocity"
    ATTITUDE = "attitude"
    HOLD = "hold"  # own position stale: the last setpoint repeated, the reference stopped
    NONE = "none"  # landed, or past the failsafe time: the autopilot flies its own failsafe


@dataclass(frozen=True)
class TickRecord:
    """One controller tick of one unit (local metres, east + i·north)."""

    t_s: float
    z: complex  # the glider, as last reported
    alt_m: float
    v: complex
    z_ref: complex
    v_ref: complex
    stage: int
    setpoint: SetpointKind
    peers_known: int  # peers the controller counts, held ones included
    peers_heard: int  # peers heard within peer_age_limit_s (landed ones too): the network
    switched_by: str = ""  # the stage-switch rule that moved it to stage 2 ("" until then)


#: ``agent-N.csv``: an agent's own rows, merged into the run's tracks.csv
AGENT_TRACK_COLUMNS = (
    "t_s", "x", "y", "alt_m", "vx", "vy", "ref_x", "ref_y", "ref_vx", "ref_vy", "stage",
    "setpoint", "peers_known", "peers_heard", "switched_by",
)  # fmt: skip
_TEXT_COLUMNS = ("setpoint", "switched_by")
#: ``tracks.csv`` (and ``tracks.parquet``): every unit's ticks, sorted by time then unit
TRACK_COLUMNS = (
    "t", "unit", "lat", "lon", "alt", "x", "y", "vx", "vy", "stage", "setpoint", "ref_x", "ref_y",
    "peers_known", "peers_heard",
)  # fmt: skip


class AgentTrackWriter:
    """Writes an agent's :class:`TickRecord` rows as they come (a killed agent keeps its rows)."""

    def __init__(self, path: Path):
        self._fh: IO[str] = open(path, "w", newline="")
        self._csv = csv.writer(self._fh)
        self._csv.writerow(AGENT_TRACK_COLUMNS)

    def write(self, r: TickRecord) -> None:
        self._csv.writerow([
            round(r.t_s, 3), r.z.real, r.z.imag, r.alt_m, r.v.real, r.v.imag, r.z_ref.real,
            r.z_ref.imag, r.v_ref.real, r.v_ref.imag, int(r.stage), r.setpoint.value, r.peers_known,
            r.peers_heard, str(r.switched_by),
        ])  # fmt: skip

    def close(self) -> None:
        self._fh.close()


def read_agent_track(path: Path) -> tuple[list[TickRecord], int]:
    """The rows of an ``agent-N.csv`` and how many were unreadable (a row cut short when its
    agent was killed); no file: no rows."""
    rows: list[TickRecord] = []
    bad = 0
    try:
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                try:
                    rows.append(_tick_record(row))
                except (KeyError, TypeError, ValueError):
                    bad += 1
    except OSError:
        return [], 0
    return rows, bad


def read_tracks(path: Path) -> list[tuple[int, TickRecord]]:
    """A run's ``tracks.csv`` as (unit index, record): what the pictures draw, so a finished run
    can be drawn again. The file has no reference velocity nor switch rule: those read 0 and ""."""
    out = []
    with open(path, newline="") as fh:
        for n, row in enumerate(csv.DictReader(fh), start=2):
            try:
                out.append((int(row["unit"]) - 1, TickRecord(
                    float(row["t"]), complex(float(row["x"]), float(row["y"])), float(row["alt"]),
                    complex(float(row["vx"]), float(row["vy"])),
                    complex(float(row["ref_x"]), float(row["ref_y"])), 0j, int(row["stage"]),
                    SetpointKind(row["setpoint"]), int(row["peers_known"]),
                    int(row["peers_heard"]),
                )))  # fmt: skip
            except (KeyError, TypeError, ValueError) as err:
                raise ProtocolError(f"{path}: line {n}: not a tracks.csv row ({err})") from err
    return out


def _tick_record(row: dict[str, str]) -> TickRecord:
    f = {k: float(row[k]) for k in AGENT_TRACK_COLUMNS if k not in _TEXT_COLUMNS}
    switched_by = row["switched_by"]
    if not isinstance(switched_by, str):  # a row cut short: DictReader gives None
        raise ValueError("switched_by missing")
    return TickRecord(
        f["t_s"], complex(f["x"], f["y"]), f["alt_m"], complex(f["vx"], f["vy"]),
        complex(f["ref_x"], f["ref_y"]), complex(f["ref_vx"], f["ref_vy"]), int(f["stage"]),
        SetpointKind(row["setpoint"]), int(f["peers_known"]), int(f["peers_heard"]), switched_by,
    )  # fmt: skip
