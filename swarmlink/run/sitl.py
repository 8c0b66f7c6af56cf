"""sitl mode: every part of the scenario as a real process on 127.0.0.1, supervised.

Started in order, each announcing itself with its ready line: the CAN bus server, the swarm hub,
N ``swarmlink-sitl --lockstep`` (OS-chosen ports, streaming to this process with ``--out``), N
``swarmlink-agent``, and last the radio host, so its clock (wall × speedup from its start) begins
with the vehicles' sim time. This process steps every SITL to (wall since release) × speedup with
MAVLink SIM_STEP at ``STEP_HZ``, so the whole swarm shares one sim time and a slow start delays
nobody's release; it records the vehicles' MAVLink (tlog) through the same
:class:`~swarmlink.run.recording.StreamRecorder` fast mode uses; the radio host writes the CAN log
at the source. With ground stations (``--gcs``) it also routes between them and the vehicles
(:mod:`swarmlink.parts.router`). A child that dies is recorded and the run goes on; on exit (or
Ctrl-C) every child is stopped.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmlink.adapters.can.bus import remote_spec
from swarmlink.adapters.contracts import (
    HubCounters,
    RadioCounters,
    read_agent_track,
    read_control,
    read_rejections,
)
from swarmlink.adapters.mavlink.codec import SIGNING_ENV, Encoder, signing_for
from swarmlink.adapters.mavlink.messages import sim_step
from swarmlink.adapters.mavlink.transport import Address, UdpTransport, parse_udp_url
from swarmlink.errors import ParameterError
from swarmlink.parts.clock import WallClock
from swarmlink.parts.router import GcsRouter
from swarmlink.run import build
from swarmlink.run.children import Supervisor
from swarmlink.run.interrupts import raise_pending, signal_name
from swarmlink.run.outputs import Progress, write_outputs
from swarmlink.run.recording import Recorder, StreamRecorder
from swarmlink.run.scoring import keeping_up, lost_units, outcome, sum_counts
from swarmlink.scenario import Scenario

STEP_HZ = 10.0  # how often (wall) the orchestrator moves the SITLs' lock-step clock on
LISTEN_S = 0.01  # longest wait (real s) for the vehicles' streams between steps
GCS_IDS = (255, 190)  # the orchestrator speaks as a ground station (MAVProxy's ids)


@dataclass
class Flight:
    """The orchestrator's side of a flight: lock-step, recording, deaths and fault injection."""

    scn: Scenario
    sup: Supervisor
    rec: Recorder
    listener: UdpTransport
    sitl_port: dict[int, int]  # unit -> its SITL's UDP port
    kill_at: dict[str, float] = field(default_factory=dict)  # child's name -> sim s to SIGKILL it
    gcs: tuple[UdpTransport, GcsRouter] | None = None  # the ground-station port and its routes
    dead: set[int] = field(default_factory=set)
    t_s: float = 0.0

    def __post_init__(self) -> None:
        names = [c.name for c in self.sup.children]
        unknown = sorted(set(self.kill_at) - set(names))
        if unknown:
            raise ParameterError(f"kill_at: no child named {', '.join(unknown)}; the run's "
                                 f"children are {', '.join(names)}")
        self.clock = WallClock(self.scn.speedup)  # starts now: the release
        self.stream = StreamRecorder(
            self.rec, self.listener, {("127.0.0.1", p): k for k, p in self.sitl_port.items()},
            self.clock, stamp=time.time,
        )  # fmt: skip
        self._enc = Encoder(*GCS_IDS, signing_for(self.scn.mavlink.signing_key))
        self._next_step = 0.0

    def fly(self, progress: Progress) -> float:
        """Until every unit has landed or is lost, or the time limit; returns the sim time."""
        while True:
            self.t_s = self.clock.now_s()
            if time.monotonic() >= self._next_step:
                self._step(self.t_s)
                self._next_step = time.monotonic() + 1.0 / STEP_HZ
            self.listener.wait(LISTEN_S)
            self.stream.poll()
            self._route()
            self._faults()
            raise_pending()
            progress(self.t_s, self.rec.landed_count())
            if self.rec.done(self.dead) or self.t_s >= self.scn.time_limit_s:
                return self.t_s

    def _step(self, t_s: float) -> None:
        for k, port in self.sitl_port.items():
            if k not in self.dead:
                self.listener.send(self._enc.pack(sim_step(t_s, k + 1)), ("127.0.0.1", port))

    def _route(self) -> None:
        if self.gcs is None:
            return
        port, router = self.gcs
        for data, source in port.drain(256):
            for packet, dest in router.route(data, source):
                port.send(packet, dest)

    def _faults(self) -> None:
        for name, t_kill in list(self.kill_at.items()):
            if self.t_s >= t_kill:
                self.sup.child(name).proc.kill()
                self.sup.record(self.t_s, name, "killed")
                del self.kill_at[name]
        for c in self.sup.check(self.t_s):
            if c.name.startswith("sitl-"):
                self.dead.add(int(c.name.split("-")[1]) - 1)


#: the per-unit processes (SITLs, agents) run this much nicer (nice(2)) than the shared ones:
#: the bus server, the hub and the radio host each serve all N units, and under the kernel's fair
#: share among 2N + 4 processes the radio host got 0.09 cores with 50 units on two cores and sent
#: 0.44 of its packets (0.90 at nice 5, with nothing else changed)
UNIT_NICE = 5
HORIZON_SLACK_S = 1.0  # the SITLs' clocks end this far past the time limit (the last step's)


def _start(scn: Scenario, out_dir: Path, sup: Supervisor, listener: UdpTransport,
           gcs_port: UdpTransport | None = None) -> dict[int, int]:
    """Every child, in order; returns each unit's SITL port."""
    spec = remote_spec(int(sup.start("canbus", build.bus_argv()).ready["port"]))
    hub = sup.start("hub", build.hub_argv(scn, spec, str(out_dir / "hub.json")))
    hub_port = hub.ready.address("udp")[1]
    out = f"udp:127.0.0.1:{listener.local_address[1]}"
    also = () if gcs_port is None else (f"udp:127.0.0.1:{gcs_port.local_address[1]}",)
    sitl_port = {}
    for k, st in enumerate(build.release_states(scn)):
        argv = build.vehicle_argv(k, st, out, scn.units.aircraft, scn.time_limit_s + HORIZON_SLACK_S,
                                  str(out_dir / f"sitl-{k + 1}.json"), also,
                                  build.vehicle_params(scn))
        c = sup.start(f"sitl-{k + 1}", argv, nice=UNIT_NICE)
        sitl_port[k] = c.ready.address("udp")[1]
    for k, port in sitl_port.items():
        tracks = str(out_dir / f"agent-{k + 1}.csv")
        counters = str(out_dir / f"agent-{k + 1}.json")
        sup.start(f"agent-{k + 1}", build.agent_argv(scn, k, port, hub_port, spec, tracks, counters),
                  nice=UNIT_NICE)
    can_log = str(out_dir / "can.blf") if scn.outputs.can_log else None
    sup.start("radiohost", build.radiohost_argv(scn, spec, can_log, str(out_dir / "radio.json")))
    return sitl_port


def run_sitl(
    scn: Scenario,
    out_dir: Path,
    progress: bool = True,
    kill_at: dict[str, float] | None = None,
    warnings: Sequence[str] = (),
    gcs: Sequence[str] = (),
) -> dict[str, Any]:
    """Run ``scn`` as real processes. ``kill_at`` {child: sim s} SIGKILLs those children mid-run
    (fault injection for tests and drills), by the names ``outcome.json`` ``events`` gives them:
    ``canbus``, ``hub``, ``radiohost``, ``sitl-N``, ``agent-N`` (N = unit id, from 1). ``gcs``:
    ground stations (``udp:HOST:PORT``) to stream every vehicle to and take commands from; the
    vehicles' ports and the router's are printed on stderr at the release. Ctrl-C during start-up
    re-raises (nothing flew); during the flight it stops the children, then scores and writes
    what was recorded."""
    stations: list[Address] = [parse_udp_url(u) for u in gcs]
    (out_dir / "logs").mkdir(parents=True, exist_ok=True)
    key = scn.mavlink.signing_key  # to the children in their environment, never on a command line
    env = {**os.environ, SIGNING_ENV: key} if key and SIGNING_ENV not in os.environ else None
    sup = Supervisor(out_dir / "logs", env)
    rec = Recorder(out_dir, scn, can_log=False)  # the radio host writes can.blf at the source
    listener = UdpTransport()  # the SITLs' streams (--out), and where our SIM_STEPs come from
    gcs_port = UdpTransport() if stations else None  # the SITLs' streams again, for the stations
    bar = Progress(scn, progress)
    flight: Flight | None = None
    interrupted: str | None = None
    cpu: dict[str, float] = {}
    try:
        ports = _start(scn, out_dir, sup, listener, gcs_port)
        routes = None
        if gcs_port is not None:
            routes = gcs_port, GcsRouter({("127.0.0.1", p): k + 1 for k, p in ports.items()},
                                         list(stations))
        _announce(ports, gcs_port, stations)
        flight = Flight(scn, sup, rec, listener, ports, dict(kill_at or {}), routes)
        cpu = _cpu_use(sup, flight, bar)
    except KeyboardInterrupt as stop:
        if flight is None:
            raise  # during start-up: nothing flew yet
        interrupted = signal_name(stop)
    finally:
        bar.close()
        sup.stop_all()
        listener.close()
        if gcs_port is not None:
            gcs_port.close()
        rec.close()
    assert flight is not None  # any failure before the flight has raised
    return _score(scn, out_dir, rec, sup, flight, interrupted, warnings, cpu)


def _cpu_use(sup: Supervisor, flight: Flight, bar: Progress) -> dict[str, float]:
    """Fly, and say where the CPU went meanwhile: cores used per kind of process (CPU seconds
    over wall seconds of the flight, start-up excluded), this orchestrator's as ``run``."""
    before, own0, wall0 = sup.cpu_by_kind(), time.process_time(), time.monotonic()
    flight.fly(bar)
    after, wall = sup.cpu_by_kind(), max(time.monotonic() - wall0, 1e-9)
    used = {k: (after[k] - before.get(k, 0.0)) / wall for k in after}
    used["run"] = (time.process_time() - own0) / wall
    return {k: round(v, 3) for k, v in used.items()}


def _announce(ports: dict[int, int], gcs_port: UdpTransport | None,
              stations: Sequence[Address]) -> None:
    """Where to watch the swarm live: each vehicle's own port (a station may talk to one
    directly), and the router's, which streams them all under their system ids."""
    listed = " ".join(f"{k + 1}:{p}" for k, p in ports.items())
    print(f"swarmlink run: vehicles (system id:udp port on 127.0.0.1): {listed}", file=sys.stderr)
    if gcs_port is not None:
        to = ", ".join(f"udp:{h}:{p}" for h, p in stations)  # type: ignore[misc]
        print(f"swarmlink run: ground stations: streaming every vehicle to {to}; stations may "
              f"also send to udp:127.0.0.1:{gcs_port.local_address[1]}", file=sys.stderr)


def _score(
    scn: Scenario, out_dir: Path, rec: Recorder, sup: Supervisor, flight: Flight,
    interrupted: str | None, warnings: Sequence[str], cpu: dict[str, float],
) -> dict[str, Any]:  # fmt: skip
    """What the children left (tracks, counters), scored like fast mode, plus the sitl figures."""
    for k in range(scn.n_units):
        rows, bad = read_agent_track(out_dir / f"agent-{k + 1}.csv")
        rec.tracks.extend((k, r) for r in rows)
        if bad:
            sup.record(flight.t_s, f"agent-{k + 1}", "unreadable track rows", count=bad)
    radio = RadioCounters.read(out_dir / "radio.json", scn.n_units)
    rec.can_log.fill(radio)  # energy and packets, before scoring
    hub = HubCounters.read(out_dir / "hub.json", scn.n_units)
    for k in range(scn.n_units):
        changes, bad = read_control(out_dir / f"sitl-{k + 1}.json")
        sup.events.extend({**change, "process": f"sitl-{k + 1}"} for change in changes)
        if bad:
            sup.record(flight.t_s, f"sitl-{k + 1}", "unreadable mode changes", count=bad)
    rejected = {
        "sitl": sum_counts(read_rejections(out_dir / f"sitl-{k + 1}.json")
                           for k in range(scn.n_units)),
        "agent": sum_counts(read_rejections(out_dir / f"agent-{k + 1}.json")
                            for k in range(scn.n_units)),
        "hub": None if hub is None else hub.rejections(),
        "radio": None if radio is None else radio.rejected,
    }
    result = outcome(scn, rec, hub, flight.t_s, lost_units(rec, flight.dead), interrupted,
                     warnings, rejected, sup.events)
    rtf = [w.real_time_factor for w in rec.watch if np.isfinite(w.real_time_factor)]
    result["sitl"] = {
        "speedup": scn.speedup,
        "real_time_factor": float(np.median(rtf)) if rtf else None,
        **keeping_up(rec, scn, None if radio is None else radio.sim_s),
        "cores_used": cpu,  # per kind of process: CPU s ÷ wall s of the flight (empty: unknown)
    }
    write_outputs(scn, rec, result, out_dir)
    return result
