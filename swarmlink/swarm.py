"""One scenario's parts, and the fast mode that runs them in one process, lock-stepped and seeded.

The parts are the same objects in both modes: per unit a :class:`sitl.node.SitlNode` (JSBSim
glider + MAVLink endpoint), an :class:`~swarmlink.agent.Agent` and a MicaZ
:class:`firmware_sim.node.RadioNode`; once per swarm the :class:`firmware_sim.air.Air` (RF medium
on CAN) and the :class:`~swarmlink.hub.SwarmHub`. In fast mode one loop steps them on integer
ticks of the controller period: vehicles advance, their datagrams reach the agents, the radios
tick, the agents tick, their setpoints reach the vehicles and their broadcasts go through the hub.
The order is fixed, so a seed fixes the outcome.

The swarm's radios are mesh peers (§5.1): every unit broadcasts, the medium reports who heard
whom, and the hub relays positions over exactly those links. The link budget of a bare MicaZ
(−39 dBm at 10 cm, −95 dBm sensitivity: ~60 m in free space) cannot span a swarm released a
kilometre out, so the swarm's channel adds 34 dB: a CC2591-class range extender (+22 dB PA,
+6 dB LNA) and 3 dBi antennas at both ends (R_0 = −5 dBm), about 3 km of free-space range at full
power; the CIR threshold is taken before despreading (``SWARM_GAMMA_T``; both constants live in
:mod:`swarmlink.scenario`, which checks the scenario's ``radio.medium`` overrides of any
:class:`firmware_sim.medium.ChannelParams` field on load).
"""

from __future__ import annotations

import logging
import math
import re
import struct
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from swarmlink.adapters.can import decode as can_decode
from swarmlink.adapters.can.record import open_writer
from swarmlink.adapters.mavlink.codec import DatagramParser
from swarmlink.agent import Agent, AgentConfig, TickRecord
from swarmlink.errors import ProtocolError
from swarmlink.hub import HubConfig, SwarmHub
from swarmlink.laws.channel import Medium
from swarmlink.laws.formation import Area
from swarmlink.parts.clock import StepClock
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import Router
from swarmlink.parts.radio.node import NodeConfig, RadioNode
from swarmlink.parts.vehicle.fdm import InitialState
from swarmlink.parts.vehicle.node import SitlNode, make_node
from swarmlink.scenario import Scenario

log = logging.getLogger(__name__)

RADIO_PERIOD_S = 1.0  # one position-size broadcast per unit per second on the radio mesh
_TOUCHDOWN = re.compile(r"touchdown (-?\d+\.\d+),(-?\d+\.\d+)")


def guarded_areas(scn: Scenario, areas: list[Area]) -> tuple[Area, ...]:
    """The areas the agents steer reference points into: each inset by ``controller.guard_m``, so a
    glider circling its reference lands inside the real area. The weights and the stage-1 circle stay
    the area's own: the switch is judged on the gliders' reported positions, which circle."""
    g = scn.controller.guard_m
    return tuple(Area(a.contour.inset(g), a.params, a.circle) for a in areas)


def agent_config(scn: Scenario, unit: int, areas: list[Area]) -> AgentConfig:
    c = scn.controller
    return AgentConfig(
        unit=unit,
        frame=scn.origin,
        areas=guarded_areas(scn, areas),
        assignment=tuple(int(a) for a in scn.assignment()),
        obstacles=tuple(scn.obstacle_contours()),
        output=c.output,
        rate_hz=c.rate_hz,
        ref_speed_max_m_s=c.ref_speed_max_m_s,
        airspeed_m_s=scn.units.airspeed_m_s,
        peer_age_limit_s=c.peer_age_limit_s,
        own_stale_s=c.own_stale_s,
        failsafe_s=c.failsafe_s,
        freeze_alt_m=c.freeze_alt_m,
        switch_quorum=c.switch_quorum,
    )


def hub_config(scn: Scenario) -> HubConfig:
    return HubConfig(
        n_units=scn.n_units,
        frame=scn.origin,
        range_m=scn.radio.range_m,
        packet_loss=scn.radio.packet_loss,
        seed=scn.seed,
    )


def release_states(scn: Scenario) -> list[InitialState]:
    """Where each glider starts: the release pattern at the release altitude above the origin."""
    z = scn.release_positions()
    lat, lon, _ = scn.origin.to_geodetic(z.real, z.imag, np.zeros(z.size))
    ground = scn.origin.alt0_m
    return [
        InitialState(
            float(lat[k]),
            float(lon[k]),
            ground + scn.units.alt_m,
            float(h),
            scn.units.airspeed_m_s,
            terrain_alt_m=ground,
        )
        for k, h in enumerate(scn.release_headings_deg())
    ]


def radio_nodes(scn: Scenario) -> list[RadioNode]:
    return [
        RadioNode(
            NodeConfig(
                node_id=k + 1,
                role="peer",
                law=scn.radio.law,
                r_t_dbm=scn.radio.R_t_dbm,
                period_s=RADIO_PERIOD_S,
            )
        )
        for k in range(scn.n_units)
    ]


def air(scn: Scenario) -> Air:
    z = scn.release_positions()
    pos = np.c_[z.real, z.imag, np.full(z.size, scn.units.alt_m)]
    medium = Medium(scn.n_units, scn.radio.channel_params(), rng=np.random.default_rng(scn.seed))
    return Air(list(range(1, scn.n_units + 1)), pos, medium)


# --- what a run leaves behind -----------------------------------------------------------------
@dataclass
class UnitWatch:
    """A vehicle as seen on its MAVLink stream: last position, touchdown, landed."""

    parser: DatagramParser = field(default_factory=DatagramParser)
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_m: float = math.nan
    touchdown: tuple[float, float] | None = None
    touchdown_t_s: float = math.nan
    # (vehicle time_boot_ms, recorder stamp) of the first and the latest position: real-time factor
    first_boot: tuple[int, float] | None = None
    last_boot: tuple[int, float] | None = None

    @property
    def real_time_factor(self) -> float:
        if (
            self.first_boot is None
            or self.last_boot is None
            or self.last_boot[1] <= self.first_boot[1]
        ):
            return math.nan
        return (
            (self.last_boot[0] - self.first_boot[0])
            / 1000.0
            / (self.last_boot[1] - self.first_boot[1])
        )


class CanLog:
    """The radio layer's frames: a python-can writer (None: no file) and what the outcome reads
    from them. Fast mode's Recorder and sitl mode's radio host each keep one."""

    def __init__(self, path: Path | None, n_units: int):
        self.writer = open_writer(path) if path is not None else None
        self.n = n_units
        self.energy_mJ = np.zeros(n_units)  # latest RADIO_STATUS per unit
        self.radio_tx = np.zeros(n_units, np.int64)  # RADIO_TX frames per unit (keeping up)

    def on_frame(self, msg: can.Message) -> None:
        if self.writer is not None:
            try:
                self.writer.on_message_received(msg)
            except (OSError, ValueError) as err:  # disk full, say: stop logging, not the radios
                log.error("CAN log: %s; no more frames are written", err)
                self.writer = None
        try:
            f = can_decode(msg)
        except ProtocolError:
            return
        if not 1 <= f.node_id <= self.n:
            return
        if f.name == "RADIO_STATUS":
            self.energy_mJ[f.node_id - 1] = float(f["energy_mJ"])
        elif f.name == "RADIO_TX":
            self.radio_tx[f.node_id - 1] += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.stop()
            self.writer = None


class Recorder:
    """tlog (MAVProxy's format: 8-byte big-endian µs timestamp + packet), CAN log (python-can
    writer; ``can_log=False`` when another process writes it), per-tick tracks, and what the
    outcome needs from the streams."""

    def __init__(self, out_dir: Path, scn: Scenario, *, can_log: bool = True):
        self.out_dir = out_dir
        out_dir.mkdir(parents=True, exist_ok=True)
        self.n = scn.n_units
        self.watch = [UnitWatch() for _ in range(self.n)]
        self.tlog = open(out_dir / "flight.tlog", "wb") if scn.outputs.tlog else None
        log_path = out_dir / "can.blf" if scn.outputs.can_log and can_log else None
        self.can_log = CanLog(log_path, self.n)
        self.tracks: list[tuple[int, TickRecord]] = []

    def vehicle(self, unit: int, data: bytes, t_s: float, stamp_s: float | None = None) -> None:
        w = self.watch[unit]
        for msg in w.parser.feed(data):
            if self.tlog is not None:
                self.tlog.write(struct.pack(">Q", int((t_s if stamp_s is None else stamp_s) * 1e6)))
                self.tlog.write(bytes(msg.get_msgbuf()))
            kind = msg.get_type()
            if kind == "GLOBAL_POSITION_INT":
                w.lat_deg, w.lon_deg, w.alt_m = (
                    msg.lat * 1e-7,
                    msg.lon * 1e-7,
                    msg.relative_alt / 1000.0,
                )
                w.last_boot = (int(msg.time_boot_ms), t_s if stamp_s is None else stamp_s)
                w.first_boot = w.first_boot or w.last_boot
            elif kind == "STATUSTEXT" and w.touchdown is None:
                m = _TOUCHDOWN.search(msg.text)
                if m:
                    w.touchdown = (float(m.group(1)), float(m.group(2)))
                    w.touchdown_t_s = t_s

    def setpoint(self, data: bytes, t_s: float) -> None:
        """A setpoint an agent sent its vehicle (fast mode: sitl agents send theirs directly)."""
        if self.tlog is not None:
            self.tlog.write(struct.pack(">Q", int(t_s * 1e6)))
            self.tlog.write(data)

    def can(self, msg: can.Message) -> None:
        self.can_log.on_frame(msg)

    def landed_count(self) -> int:
        return sum(w.touchdown is not None for w in self.watch)

    def done(self, dead: set[int]) -> bool:
        """Every unit has touched down or its vehicle is dead: the run can stop."""
        return all(w.touchdown is not None or k in dead for k, w in enumerate(self.watch))

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
        self.can_log.close()


class Progress:
    """The run's progress bar on stderr (both modes): sim seconds of the time limit, units landed."""

    def __init__(self, scn: Scenario, enabled: bool):
        from tqdm import tqdm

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


# --- fast mode ---------------------------------------------------------------------------------
class FastSwarm:
    """Every part of the scenario in this process over in-memory links, lock-stepped."""

    def __init__(self, scn: Scenario, recorder: Recorder):
        self.scn = scn
        self.rec = recorder
        areas = scn.formation_areas()
        self.clocks = [StepClock() for _ in range(scn.n_units)]
        self.vehicles: list[SitlNode] = [
            make_node(s, self.clocks[k], system_id=k + 1, aircraft=scn.units.aircraft)
            for k, s in enumerate(release_states(scn))
        ]
        self.agents = [Agent(agent_config(scn, k, areas)) for k in range(scn.n_units)]
        self.hub = SwarmHub(hub_config(scn))
        self.radios = radio_nodes(scn)
        self.router = Router([*self.radios, air(scn)])
        self.t_s = 0.0
        self.dead: set[int] = set()

    def _can(self, frames: list[can.Message], t_s: float) -> None:
        for m in frames:
            self.rec.can(m)
            self.hub.on_can(m, t_s)

    def step(self) -> None:
        dt = 1.0 / self.scn.controller.rate_hz
        self.t_s = t = self.t_s + dt
        for k, (clk, veh) in enumerate(zip(self.clocks, self.vehicles, strict=True)):
            if k in self.dead:
                continue
            clk.advance(dt)
            veh.advance()
            for pkt in veh.data_to_send():
                self.rec.vehicle(k, pkt, t)
                self.agents[k].on_vehicle(pkt, t)
        self._can(self.router.tick(t), t)
        for k, ag in enumerate(self.agents):
            out = ag.tick(t)
            for data in out.to_vehicle:
                self.rec.setpoint(data, t)
                if k not in self.dead:
                    self.vehicles[k].receive(data, ("agent", k))
            for data in out.to_swarm:
                for dst, copy in self.hub.on_datagram(k, data, t):
                    self.agents[dst].on_swarm(copy, t)
            for m in out.to_can:
                self.rec.can(m)
                self._can(self.router.receive(m, t), t)
            if out.record is not None:
                self.rec.tracks.append((k, out.record))

    def kill(self, unit: int) -> None:
        """The unit's vehicle stops (a dead SITL): no more datagrams, no more setpoints taken."""
        self.dead.add(unit)

    def run(self, progress: Callable[[float, int], None] | None = None) -> float:
        limit = self.scn.time_limit_s
        while self.t_s < limit - 1e-9:
            self.step()
            if progress is not None:
                progress(self.t_s, self.rec.landed_count())
            if self.rec.done(self.dead):
                break
        return self.t_s


def lost_units(rec: Recorder, dead: set[int]) -> list[int]:
    """Units without a touchdown, or whose vehicle died (a dead SITL's last report is no landing)."""
    return sorted(k for k, w in enumerate(rec.watch) if w.touchdown is None or k in dead)
