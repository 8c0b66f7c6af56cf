"""sitl mode: every part of the scenario as a real process on 127.0.0.1, supervised.

Started in order, each printing its address (the radio host: ``ready``) on its first stdout
line: the CAN bus server (``swarmlink-radio bus``), the swarm hub (``python -m swarmlink.hub``), N
``swarmlink-sitl`` (``--instance i``, OS-chosen ports, streaming to this process with ``--out``), N
``swarmlink-agent``, and last the radio host (``python -m swarmlink.radiohost``: the MicaZ firmware
of every unit and the RF medium), so its clock starts with the vehicles' sim time. This process
records the vehicles' MAVLink (tlog); the radio host writes the CAN log (BLF) at the source. It
shows progress and stops when every unit has landed or is lost, or at the time limit. A child that
dies is recorded and the run goes on; on exit (or Ctrl-C) every child is stopped.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from swarmlink.adapters.can.bus import remote_spec
from swarmlink.adapters.mavlink.codec import Encoder, mavlink
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.agent import read_track
from swarmlink.errors import SwarmlinkError
from swarmlink.parts.vehicle.endpoint import MAV_CMD_SIM_STEP
from swarmlink.parts.vehicle.fdm import InitialState
from swarmlink.procutil import first_line, scenario_argv
from swarmlink.scenario import Scenario
from swarmlink.swarm import RADIO_PERIOD_S, Progress, Recorder, lost_units, release_states

STARTUP_S = 60.0  # generous: N JSBSim processes importing on 2 cores
STEP_HZ = 20.0  # how often (wall) the orchestrator moves the SITLs' lock-step clock on
STOP_S = 10.0


class ChildError(SwarmlinkError, RuntimeError):
    """A child process did not start (names the command and what it printed)."""


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[str]
    log: IO[str]
    first_line: str = ""
    died_at_s: float | None = None

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None


@dataclass
class Supervisor:
    out_dir: Path
    children: list[Child] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)

    def start(self, name: str, argv: list[str]) -> Child:
        log = open(self.out_dir / "logs" / f"{name}.log", "w")
        proc = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=log, text=True, stdin=subprocess.DEVNULL
        )
        child = Child(name, proc, log)
        self.children.append(child)
        child.first_line = first_line(proc, STARTUP_S)
        if child.first_line:
            return child
        log.flush()
        tail = (self.out_dir / "logs" / f"{name}.log").read_text()[-800:]
        raise ChildError(
            f"{name} ({' '.join(argv)}) did not start: exit {proc.poll()}; stderr: {tail}"
        )

    def check(self, t_s: float) -> list[Child]:
        """Children that died since the last check; each is recorded once."""
        dead = []
        for c in self.children:
            if c.died_at_s is None and not c.alive:
                c.died_at_s = t_s
                self.events.append(
                    {
                        "t_s": round(t_s, 3),
                        "process": c.name,
                        "event": "died",
                        "exit_code": c.proc.returncode,
                    }
                )
                dead.append(c)
        return dead

    def stop_all(self) -> None:
        for c in reversed(self.children):
            if c.alive:
                c.proc.terminate()
        end = time.monotonic() + STOP_S
        for c in reversed(self.children):
            try:
                c.proc.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait()
            c.log.close()
            if c.proc.stdout is not None:
                c.proc.stdout.close()


def _py(*args: str) -> list[str]:
    return [sys.executable, "-m", *args]


def _sitl_argv(k: int, st: InitialState, out: str, aircraft: str) -> list[str]:
    """``swarmlink-sitl`` for unit k, lock-stepped: it waits for our SIM_STEP before it flies, so
    every unit is released at the same sim instant however long the processes took to start."""
    flags = {
        "--instance": k,
        "--port": 0,
        "--out": out,
        "--lat": st.lat_deg,
        "--lon": st.lon_deg,
        "--alt-m": st.alt_m,
        "--terrain-alt-m": st.terrain_alt_m,
        "--heading-deg": st.heading_deg,
        "--airspeed-m-s": st.airspeed_m_s,
        "--aircraft": aircraft,
    }
    args = (x for kv in flags.items() for x in (kv[0], str(kv[1])))
    return _py("swarmlink.parts.vehicle", "--lockstep", *args)


def run_sitl(
    scn: Scenario,
    out_dir: Path,
    progress: bool = True,
    kill_sitl_at: dict[int, float] | None = None,
) -> dict[str, Any]:
    """Run ``scn`` as real processes. ``kill_sitl_at`` {unit: sim s} kills those SITLs mid-run
    (fault injection for tests and drills).

    The clock: this process steps every SITL to (wall since release) × speedup with MAVLink
    SIM_STEP at ``STEP_HZ``; each agent runs on its own vehicle's time (``time_boot_ms``), so the
    whole swarm shares one sim time and a slow start delays nobody's release.
    """
    from swarmlink.orchestrator import outcome, write_outputs

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "logs").mkdir(exist_ok=True)
    for stale in ("hub.json", "radio.json"):  # a child killed before writing must not leave
        (out_dir / stale).unlink(missing_ok=True)  # the last run's counters to be read as ours
    sup = Supervisor(out_dir)
    rec = Recorder(out_dir, scn, can_log=False)  # the radio host writes can.blf at the source
    listener = UdpTransport()  # the SITLs' streams (--out), and where our SIM_STEPs come from
    step_enc = Encoder(255, 190)  # the orchestrator speaks as a ground station (MAVProxy's ids)
    s_argv = scenario_argv(scn)
    kill_sitl_at = dict(kill_sitl_at or {})
    sitl_port: dict[int, int] = {}
    t_sim = 0.0
    dead_units: set[int] = set()
    bar = Progress(scn, progress)
    t0: float | None = None  # wall time of the release
    interrupted = False
    try:
        spec = remote_spec(
            int(
                sup.start("canbus", _py("swarmlink.parts.radio", "bus", "--port", "0")).first_line.split()[
                    -1
                ]
            )
        )
        hub = sup.start(
            "hub",
            _py(
                "swarmlink.hub",
                *s_argv,
                "--bus",
                spec,
                "--port",
                "0",
                "--counters",
                str(out_dir / "hub.json"),
            ),
        )
        hub_port = int(hub.first_line.rsplit(":", 1)[-1])
        out = f"udp:127.0.0.1:{listener.local_address[1]}"
        for k, st in enumerate(release_states(scn)):
            c = sup.start(f"sitl-{k + 1}", _sitl_argv(k, st, out, scn.units.aircraft))
            sitl_port[k] = int(c.first_line.rsplit(":", 1)[-1])
        for k in range(scn.n_units):
            tracks = str(out_dir / f"agent-{k + 1}.csv")
            sup.start(f"agent-{k + 1}", _py(
                "swarmlink.agent", *s_argv, "--unit", str(k), "--vehicle", f"127.0.0.1:{sitl_port[k]}",
                "--hub", f"127.0.0.1:{hub_port}", "--bus", spec, "--tracks", tracks,
            ))  # fmt: skip
        # last, so its clock (wall × speedup from its start) begins with the vehicles' sim time
        log_args = ["--can-log", str(out_dir / "can.blf")] if scn.outputs.can_log else []
        sup.start("radiohost", _py("swarmlink.parts.radio.host", *s_argv, "--bus", spec, *log_args,
                                   "--counters", str(out_dir / "radio.json")))
        unit_of_port = {p: k for k, p in sitl_port.items()}
        t0 = time.monotonic()
        next_step = t0
        while True:
            now = time.monotonic()
            t_sim = (now - t0) * scn.speedup
            if now >= next_step:
                for k, port in sitl_port.items():
                    if k not in dead_units:
                        listener.send(
                            step_enc.pack(
                                mavlink.MAVLink_command_long_message(
                                    k + 1, 1, MAV_CMD_SIM_STEP, 0, t_sim, 0, 0, 0, 0, 0, 0
                                )
                            ),
                            ("127.0.0.1", port),
                        )
                next_step = now + 1.0 / STEP_HZ
            got = listener.recv(timeout_s=0.01)
            while got is not None:
                data, addr = got
                unit = unit_of_port.get(addr[1]) if isinstance(addr, tuple) else None
                if unit is not None:
                    rec.vehicle(unit, data, t_sim, stamp_s=time.time())
                got = listener.recv(timeout_s=0)
            for unit, t_kill in list(kill_sitl_at.items()):
                if t_sim >= t_kill:
                    victim = next(c for c in sup.children if c.name == f"sitl-{unit + 1}")
                    victim.proc.kill()
                    sup.events.append(
                        {"t_s": round(t_sim, 3), "process": victim.name, "event": "killed"}
                    )
                    del kill_sitl_at[unit]
            for c in sup.check(t_sim):
                if c.name.startswith("sitl-"):
                    dead_units.add(int(c.name.split("-")[1]) - 1)
            bar(t_sim, rec.landed_count())
            if rec.done(dead_units):
                break
            if t_sim >= scn.time_limit_s:
                break
    except KeyboardInterrupt:  # Ctrl-C: stop the children; then score and write what was recorded
        if t0 is None:
            raise  # during start-up: nothing flew yet
        interrupted = True
    finally:
        bar.close()
        sup.stop_all()
        listener.close()
        rec.close()
    for k in range(scn.n_units):
        path = out_dir / f"agent-{k + 1}.csv"
        if path.exists():
            with open(path, newline="") as fh:
                rec.tracks.extend((k, read_track(row)) for row in csv.DictReader(fh))
    counters = _hub_counters(out_dir / "hub.json", scn.n_units)
    radio_s = _radio_counters(rec, out_dir / "radio.json")  # energy and packets, before scoring
    lost = lost_units(rec, dead_units)
    result = outcome(scn, rec, counters[0], counters[1], t_sim, lost, interrupted=interrupted)
    result["events"] = sup.events
    rtf = [w.real_time_factor for w in rec.watch if np.isfinite(w.real_time_factor)]
    result["sitl"] = {
        "speedup": scn.speedup,
        "real_time_factor": float(np.median(rtf)) if rtf else None,
        **keeping_up(rec, scn, radio_s),
    }
    write_outputs(scn, rec, result, out_dir)
    return result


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


def _radio_counters(rec: Recorder, path: Path) -> float | None:
    """Fill the recorder's radio figures from the radio host's counters; returns the sim seconds
    they span. None if the radio host died unrecorded: the energy is then unknown (NaN, null in
    outcome.json), not zero."""
    try:
        data = json.loads(path.read_text())
        tx, energy = np.asarray(data["radio_tx"]), np.asarray(data["energy_mJ"], dtype=float)
        span = float(data["sim_s"])
    except (OSError, ValueError, KeyError, TypeError):
        tx = energy = None
    n = rec.can_log.radio_tx.shape
    if tx is None or energy is None or tx.shape != n or energy.shape != n:
        rec.can_log.energy_mJ[:] = np.nan
        return None
    rec.can_log.radio_tx[:], rec.can_log.energy_mJ[:] = tx, energy
    return span


def _hub_counters(path: Path, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The hub's per-link counters; zeros (and a NaN delivery ratio) if the hub died unrecorded."""
    try:
        data = json.loads(path.read_text())
        return np.asarray(data["delivered"]), np.asarray(data["dropped"])
    except (OSError, ValueError, KeyError):
        return np.zeros((n, n)), np.zeros((n, n))
