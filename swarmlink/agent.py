"""The per-vehicle controller daemon: formation controller in, MAVLink setpoints out (sans-I/O core).

Fixed-wing reality (DESIGN): a glider cannot hover, so the thesis' point mass is the unit's
*reference point*. Each tick (``rate_hz`` of the clock it is given) the agent evaluates the
formation controller at its reference point against the peers it currently knows, integrates
``m z̈ = u`` for the reference (semi-implicit Euler, speed capped at ``ref_speed_max_m_s`` so the
glider can follow), and sends the vehicle a setpoint that tracks the reference:

* ``position``: SET_POSITION_TARGET_GLOBAL_INT, position-only — the autopilot flies to the point and
  circles it (standard MAVLink, so any autopilot that takes GUIDED targets can be driven); ours
  lands on it (``sitl.autopilot``'s final glide);
* ``velocity``: SET_POSITION_TARGET_GLOBAL_INT, velocity-only — the course to the reference point
  at the cruise airspeed; the glider overflies the point and turns back, circling it;
* ``attitude``: SET_ATTITUDE_TARGET — bank proportional to the course error to the reference point
  (±``BANK_MAX_DEG``), a fixed glide pitch; the agent closes the guidance loop itself.

Peers are known only through the swarm network: each agent sends its own reference point
(POSITION_TARGET_GLOBAL_INT, MAVLink's "current commanded position") and its vehicle's
GLOBAL_POSITION_INT, relayed by the hub when the RF medium delivers the link; a peer counts with its
reference when heard within ``peer_age_limit_s``, else with its vehicle's position. A peer's stage
travels in its agent's HEARTBEAT (component MAV_COMP_ID_ONBOARD_COMPUTER, ``custom_mode`` = stage).
The stage rule with unheard peers is :meth:`swarmlink.formation.Formation.update_stage`'s: a unit
switches when every unit it knows of is inside the stage-1 circle and it knows at least
``switch_quorum`` of its area, or when it hears a unit that has switched. Own position older than
``own_stale_s``: hold (the reference stops, the last setpoint is repeated); older than
``failsafe_s``: no more setpoints, so the autopilot falls back to its own failsafe (our SITL orbits
where it is).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import can
import numpy as np

from swarmlink.adapters.can import clamp as can_clamp
from swarmlink.adapters.can import encode as can_encode
from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.errors import ParameterError
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import STAGE_COHESIVE, Area, Formation, check_step, integrate
from swarmlink.laws.geo import LocalFrame

M = mavlink
COMP_AGENT = M.MAV_COMP_ID_ONBOARD_COMPUTER  # 191: the agent's own component id
POS_ONLY = 0b0000_1111_1111_1000  # type_mask: use x/y/z (lat/lon/alt) only
VEL_ONLY = 0b0000_1111_1100_0111  # type_mask: use vx/vy/vz only
GLIDE_PITCH_DEG = -4.0  # attitude mode: nominal glide pitch; the SITL clamps it for airspeed
BANK_MAX_DEG = 30.0  # attitude mode: commanded bank limit
BANK_PER_RAD = 40.0  # attitude mode: degrees of bank per radian of course error
LANDED_ALT_M = 0.5  # a peer this close to the ground has landed: not a formation member any more
SWARM_PERIOD_S = 0.5  # own position to the swarm network at most this often (2 Hz)
MAX_CATCHUP = 5  # a late tick moves the reference by at most this many controller periods


@dataclass(frozen=True)
class AgentConfig:
    unit: int  # 0-based; MAVLink system id = unit + 1 (ArduPilot SITL's --instance rule)
    frame: LocalFrame  # scenario origin; alt0_m is the ground elevation AMSL
    areas: tuple[Area, ...]
    assignment: tuple[int, ...]  # area index of every unit of the swarm
    # no defaults below: the scenario's are the only ones (swarm.agent_config passes every field)
    output: str  # velocity | attitude | position
    rate_hz: float
    ref_speed_max_m_s: float
    airspeed_m_s: float
    peer_age_limit_s: float
    own_stale_s: float
    failsafe_s: float
    freeze_alt_m: float | None
    switch_quorum: float
    obstacles: tuple[Contour, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.assignment)
        if not 0 <= self.unit < n:
            raise ParameterError(f"agent unit={self.unit!r}: expected 0..{n - 1}")
        if self.output not in ("velocity", "attitude", "position"):
            raise ParameterError(
                f"agent output={self.output!r}: expected velocity, attitude or position"
            )
        for key in (
            "rate_hz",
            "ref_speed_max_m_s",
            "airspeed_m_s",
            "peer_age_limit_s",
            "own_stale_s",
        ):
            if not getattr(self, key) > 0:
                raise ParameterError(f"agent {key}={getattr(self, key)!r}: expected > 0")
        if not self.failsafe_s > self.own_stale_s:
            raise ParameterError("agent failsafe_s must exceed own_stale_s")
        for area in self.areas:  # a late tick integrates up to MAX_CATCHUP periods in one step
            check_step(area.params, MAX_CATCHUP * self.dt_s)

    @property
    def system_id(self) -> int:
        return self.unit + 1

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class Fix:
    """A position report: where, how high above the ground, how fast, and when it was received."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # above the origin ground
    v: complex  # ground velocity east + i·north, m/s
    t_rx_s: float  # agent clock at reception
    time_boot_ms: int


@dataclass
class TickRecord:
    t_s: float
    z: complex  # the glider, as last reported
    alt_m: float
    v: complex
    z_ref: complex
    v_ref: complex
    stage: int
    setpoint: str  # what went to the vehicle: "position", "velocity", "attitude", "hold", "none"
    peers_known: int


@dataclass
class TickOutput:
    to_vehicle: list[bytes] = field(default_factory=list)
    to_swarm: list[bytes] = field(default_factory=list)
    to_can: list[can.Message] = field(default_factory=list)
    record: TickRecord | None = None


class Agent:
    """One unit's controller; feed it bytes with :meth:`on_vehicle` / :meth:`on_swarm`, call
    :meth:`tick` at ``rate_hz`` of its clock, send what comes back."""

    def __init__(self, cfg: AgentConfig):
        self.cfg = cfg
        self.n_units = len(cfg.assignment)
        self.form = Formation(
            list(cfg.areas),
            np.asarray(cfg.assignment),
            cfg.obstacles,
            cfg.freeze_alt_m,
            cfg.switch_quorum,
        )
        self.enc = Encoder(cfg.system_id, COMP_AGENT)
        self.vehicle_parser = DatagramParser()
        self.swarm_parser = DatagramParser()
        self.own: Fix | None = None
        self.peers: dict[
            int, Fix
        ] = {}  # unit index -> its vehicle's last GLOBAL_POSITION_INT heard
        self.peer_refs: dict[int, Fix] = {}  # unit index -> its agent's last reference point heard
        self.peer_stage: dict[int, int] = {}
        self.z_ref: complex | None = None
        self.v_ref = 0j
        self.landed = False
        self.last_setpoint: bytes | None = None
        self.rejected_peer_msgs = 0
        self._next_heartbeat_s = 0.0
        self._next_forward_s = 0.0
        self._forward: list[bytes] = []
        # asked of the vehicle until it ACKs: fly the scenario's airspeed when guided; no ATTITUDE
        # stream (the agent steers from GLOBAL_POSITION_INT alone)
        self._pending_commands: dict[int, tuple[float, ...]] = {
            M.MAV_CMD_DO_CHANGE_SPEED: (0.0, cfg.airspeed_m_s, -1.0),
            M.MAV_CMD_SET_MESSAGE_INTERVAL: (float(M.MAVLINK_MSG_ID_ATTITUDE), -1.0),
        }
        self._next_command_s = 0.0
        self._next_radio_s = 0.0
        self._next_ref_s = 0.0
        self._last_step_s: float | None = None  # when the reference last moved (agent clock)

    @property
    def stage(self) -> int:
        return int(self.form.stage[self.cfg.unit])

    # --- input ---------------------------------------------------------------------------------
    def on_vehicle(self, data: bytes, now_s: float) -> None:
        """A datagram from the own vehicle; its GLOBAL_POSITION_INT is kept and forwarded to the
        swarm at most every ``SWARM_PERIOD_S``."""
        for msg in self.vehicle_parser.feed(data):
            if msg.get_srcSystem() != self.cfg.system_id:
                continue
            kind = msg.get_type()
            if kind == "GLOBAL_POSITION_INT":
                fix = self._fix(msg, now_s)
                if fix is not None:
                    self.own = fix
                    if now_s >= self._next_forward_s:
                        self._forward.append(bytes(msg.get_msgbuf()))
                        self._next_forward_s = now_s + SWARM_PERIOD_S
            elif kind == "EXTENDED_SYS_STATE":
                # the vehicle's own word, not a height: a glider floats in ground effect below
                # half a metre for seconds, and without setpoints it would fly off in failsafe
                self.landed = self.landed or msg.landed_state == M.MAV_LANDED_STATE_ON_GROUND
            elif kind == "COMMAND_ACK" and msg.command in self._pending_commands:
                if msg.result == M.MAV_RESULT_ACCEPTED:
                    self._pending_commands.pop(msg.command)

    def on_swarm(self, data: bytes, now_s: float) -> None:
        """A datagram from the swarm network: peers' positions and their agents' stage heartbeats."""
        for msg in self.swarm_parser.feed(data):
            unit = msg.get_srcSystem() - 1
            if unit == self.cfg.unit or not 0 <= unit < self.n_units:
                self.rejected_peer_msgs += unit != self.cfg.unit
                continue
            kind = msg.get_type()
            if kind == "GLOBAL_POSITION_INT":
                fix = self._fix(msg, now_s)
                if fix is not None:
                    self.peers[unit] = fix
            elif kind == "POSITION_TARGET_GLOBAL_INT" and msg.get_srcComponent() == COMP_AGENT:
                fix = self._fix(msg, now_s)
                if fix is not None:
                    self.peer_refs[unit] = fix
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == COMP_AGENT:
                stage = int(msg.custom_mode)
                if stage in (1, 2, 3):
                    self.peer_stage[unit] = max(stage, self.peer_stage.get(unit, 1))

    def _fix(self, msg: M.MAVLink_global_position_int_message, now_s: float) -> Fix | None:
        if msg.get_type() == "GLOBAL_POSITION_INT":
            lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        else:
            lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            self.rejected_peer_msgs += 1
            return None
        if msg.get_type() == "GLOBAL_POSITION_INT":
            v = complex(msg.vy / 100.0, msg.vx / 100.0)  # NED cm/s -> east + i·north m/s
            alt_m = msg.relative_alt / 1000.0
        else:  # POSITION_TARGET_GLOBAL_INT: m/s, and alt carries the sender's height above ground
            v, alt_m = complex(msg.vy, msg.vx), float(msg.alt)
            if not (math.isfinite(alt_m) and math.isfinite(v.real) and math.isfinite(v.imag)):
                self.rejected_peer_msgs += 1
                return None
        return Fix(lat, lon, alt_m, v, now_s, int(msg.time_boot_ms))

    def _local(self, fixes: list[Fix]) -> np.ndarray:
        """Local positions of several fixes in one pymap3d call (the laws' complex metres)."""
        lat = np.array([f.lat_deg for f in fixes])
        lon = np.array([f.lon_deg for f in fixes])
        return np.atleast_1d(self.cfg.frame.to_complex(lat, lon))

    # --- the controller -------------------------------------------------------------------------
    def tick(self, now_s: float) -> TickOutput:
        cfg = self.cfg
        out = TickOutput(to_swarm=self._forward)
        self._forward = []
        if now_s >= self._next_heartbeat_s:
            out.to_swarm.append(self._heartbeat())
            self._next_heartbeat_s = now_s + 1.0
        own = self.own
        if own is None:
            return out
        if self._pending_commands and now_s >= self._next_command_s:
            for cmd, params in self._pending_commands.items():
                p = [*params, *[0.0] * (7 - len(params))]
                out.to_vehicle.append(
                    self.enc.pack(M.MAVLink_command_long_message(cfg.system_id, 1, cmd, 0, *p))
                )
            self._next_command_s = now_s + 1.0
        visible = self._visible(now_s)
        zs = self._local([own, *visible.values()])
        own_z = complex(zs[0])
        peer_z = {
            j: (zj, f.alt_m) for (j, f), zj in zip(visible.items(), zs[1:].tolist(), strict=True)
        }
        if self.z_ref is None:
            self.z_ref = own_z  # the reference starts where the unit is released
        if now_s >= self._next_ref_s:  # peers reckon with our reference point (fixed-wing reality)
            out.to_swarm.append(self._reference_msg(own))
            self._next_ref_s = now_s + SWARM_PERIOD_S
        if now_s >= self._next_radio_s:  # tell the RF medium where this unit's radio is, 1 Hz
            out.to_can.append(
                can_encode(
                    "RADIO_POSITION",
                    cfg.system_id,
                    x_m=can_clamp("RADIO_POSITION", "x_m", round(own_z.real, 2)),
                    y_m=can_clamp("RADIO_POSITION", "y_m", round(own_z.imag, 2)),
                    z_m=can_clamp("RADIO_POSITION", "z_m", round(own.alt_m, 1)),
                )
            )
            self._next_radio_s = now_s + 1.0
        age = now_s - own.t_rx_s
        if self.landed or age > cfg.failsafe_s:
            kind = "none"  # landed, or the autopilot's own failsafe takes over
        elif age > cfg.own_stale_s:
            kind = "hold"
            self._last_step_s = None  # the reference stops; it does not catch up afterwards
            if self.last_setpoint is not None:
                out.to_vehicle.append(self.last_setpoint)
        else:
            stage_before = self.stage
            self._step_reference(peer_z, self._reference_dt(now_s))
            if self.stage != stage_before:
                out.to_swarm.append(self._heartbeat())  # the switch spreads at once
            kind = cfg.output
            sp = self._setpoint(own, own_z)
            self.last_setpoint = sp
            out.to_vehicle.append(sp)
        out.record = TickRecord(
            now_s, own_z, own.alt_m, own.v, self.z_ref, self.v_ref, self.stage, kind, len(visible)
        )
        return out

    def _visible(self, now_s: float) -> dict[int, Fix]:
        """Peers to reckon with now: each one's reference point if its agent was heard lately, else
        its vehicle's position; never a landed one."""
        limit = self.cfg.peer_age_limit_s
        out: dict[int, Fix] = {}
        for j in sorted(set(self.peers) | set(self.peer_refs)):
            for f in (self.peer_refs.get(j), self.peers.get(j)):
                if f is not None and now_s - f.t_rx_s <= limit:
                    if f.alt_m > LANDED_ALT_M:
                        out[j] = f
                    break
        return out

    def _reference_dt(self, now_s: float) -> float:
        """The sim time this reference step covers: the controller period, or the time since the
        last step when the process ran late (up to ``MAX_CATCHUP`` periods), so a loaded machine
        slows the controller's wall rate, not its reference point's dynamics."""
        dt = self.cfg.dt_s
        last, self._last_step_s = self._last_step_s, now_s
        if last is None or abs(now_s - last - dt) < 1e-6:
            return dt
        return min(max(now_s - last, 0.0), MAX_CATCHUP * dt)  # no floor: lateness is not time

    def _step_reference(self, peer_z: dict[int, tuple[complex, float]], dt: float) -> None:
        cfg, n, i = self.cfg, self.n_units, self.cfg.unit
        assert self.own is not None and self.z_ref is not None
        z = np.zeros(n, np.complex128)
        alt = np.full(n, np.inf)
        mask = np.zeros(n, bool)
        for j, (zj, alt_j) in peer_z.items():
            z[j], alt[j], mask[j] = zj, alt_j, True
        z[i], alt[i] = self.z_ref, self.own.alt_m
        v = np.zeros(n, np.complex128)
        v[i] = self.v_ref
        for j, st in self.peer_stage.items():  # what the others said of their stage
            if self.form.stage[j] == STAGE_COHESIVE:
                self.form.stage[j] = st
        u = self.form.control(
            z,
            v,
            alt_m=alt,
            known=np.broadcast_to(z, (n, n)).copy(),
            known_mask=np.broadcast_to(mask, (n, n)).copy(),
            rows=[i],
        )[i]
        m = cfg.areas[cfg.assignment[i]].params.m
        _, vr = integrate(
            np.array([self.z_ref]), np.array([self.v_ref]), np.array([u]), m, dt
        )
        v_new = complex(vr[0])
        if abs(v_new) > cfg.ref_speed_max_m_s:
            v_new *= cfg.ref_speed_max_m_s / abs(v_new)
        self.v_ref = v_new
        self.z_ref = self.z_ref + v_new * dt  # integrate's position step, at the capped speed

    def _setpoint(self, own: Fix, own_z: complex) -> bytes:
        cfg = self.cfg
        assert self.z_ref is not None
        t_ms = own.time_boot_ms
        target = self.cfg.system_id
        to_ref = self.z_ref - own_z
        if cfg.output == "attitude":
            course_err = _wrap(np.angle(to_ref) - np.angle(own.v)) if abs(own.v) > 0.5 else 0.0
            # angles here are math angles (from east, counter-clockwise); a positive error means
            # the reference is to the left, which is a negative (left) bank in NED
            bank = -max(-BANK_MAX_DEG, min(BANK_MAX_DEG, BANK_PER_RAD * course_err))
            q = _quaternion(math.radians(bank), math.radians(GLIDE_PITCH_DEG))
            msg = M.MAVLink_set_attitude_target_message(t_ms, target, 1, 0b0000_0111, q, 0, 0, 0, 0)
            return self.enc.pack(msg)
        lat, lon, _ = cfg.frame.to_geodetic(self.z_ref.real, self.z_ref.imag, 0.0)
        lat_i, lon_i = round(float(lat) * 1e7), round(float(lon) * 1e7)
        frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        if cfg.output == "position":
            msg = M.MAVLink_set_position_target_global_int_message(
                t_ms, target, 1, frame, POS_ONLY, lat_i, lon_i, own.alt_m, 0, 0, 0, 0, 0, 0, 0, 0
            )
        else:
            if abs(to_ref) > 1e-6:
                direction = to_ref / abs(to_ref)
            else:
                direction = own.v / abs(own.v) if abs(own.v) > 0 else 1 + 0j
            vel = direction * cfg.airspeed_m_s  # east + i·north
            msg = M.MAVLink_set_position_target_global_int_message(
                t_ms,
                target,
                1,
                frame,
                VEL_ONLY,
                lat_i,
                lon_i,
                own.alt_m,
                vel.imag,
                vel.real,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        return self.enc.pack(msg)

    def _reference_msg(self, own: Fix) -> bytes:
        """POSITION_TARGET_GLOBAL_INT, MAVLink's "current commanded position": the reference point."""
        assert self.z_ref is not None
        lat, lon, _ = self.cfg.frame.to_geodetic(self.z_ref.real, self.z_ref.imag, 0.0)
        msg = M.MAVLink_position_target_global_int_message(
            own.time_boot_ms,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            POS_ONLY & VEL_ONLY,
            round(float(lat) * 1e7),
            round(float(lon) * 1e7),
            own.alt_m,
            self.v_ref.imag,
            self.v_ref.real,
            0,
            0,
            0,
            0,
            0,
            0,
        )
        return self.enc.pack(msg)

    def _heartbeat(self) -> bytes:
        msg = M.MAVLink_heartbeat_message(
            M.MAV_TYPE_ONBOARD_CONTROLLER,
            M.MAV_AUTOPILOT_INVALID,
            0,
            self.stage,
            M.MAV_STATE_ACTIVE,
            3,
        )
        return self.enc.pack(msg)


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


def _quaternion(roll: float, pitch: float) -> list[float]:
    cr, sr, cp, sp = (
        math.cos(roll / 2),
        math.sin(roll / 2),
        math.cos(pitch / 2),
        math.sin(pitch / 2),
    )
    return [cr * cp, sr * cp, cr * sp, -sr * sp]


class VehicleTime:
    """An agent process's clock: its vehicle's ``time_boot_ms``, run on at wall × speedup between
    position reports (so a silent vehicle ages), never backwards. Every agent of a run thus shares
    the sim time the orchestrator steps the vehicles on."""

    def __init__(self, agent: Agent, speedup: float):
        self._agent, self._speedup, self._wall = agent, speedup, time.monotonic
        self._seen: tuple[int, float] | None = None
        self._last = 0.0

    def __call__(self) -> float:
        own = self._agent.own
        if own is None:
            return 0.0
        if self._seen is None or self._seen[0] != own.time_boot_ms:
            self._seen = (own.time_boot_ms, self._wall())
        now = self._seen[0] / 1000.0 + (self._wall() - self._seen[1]) * self._speedup
        self._last = max(self._last, now)
        return self._last


TRACK_FIELDS = (
    "t_s",
    "x",
    "y",
    "alt_m",
    "vx",
    "vy",
    "ref_x",
    "ref_y",
    "ref_vx",
    "ref_vy",
    "stage",
    "setpoint",
    "peers_known",
)


def track_row(r: TickRecord) -> list[object]:
    return [
        round(r.t_s, 3),
        r.z.real,
        r.z.imag,
        r.alt_m,
        r.v.real,
        r.v.imag,
        r.z_ref.real,
        r.z_ref.imag,
        r.v_ref.real,
        r.v_ref.imag,
        r.stage,
        r.setpoint,
        r.peers_known,
    ]


def read_track(row: dict[str, str]) -> TickRecord:
    f = {k: float(row[k]) for k in TRACK_FIELDS if k != "setpoint"}
    return TickRecord(
        f["t_s"],
        complex(f["x"], f["y"]),
        f["alt_m"],
        complex(f["vx"], f["vy"]),
        complex(f["ref_x"], f["ref_y"]),
        complex(f["ref_vx"], f["ref_vy"]),
        int(f["stage"]),
        row["setpoint"],
        int(f["peers_known"]),
    )


def main(argv: list[str] | None = None) -> int:
    """`swarmlink-agent`: one unit's controller daemon against its vehicle, the swarm hub and CAN.

        swarmlink-agent --scenario FILE|default --unit 0 --vehicle 127.0.0.1:5760 \\
            --hub 127.0.0.1:PORT [--bus remote:127.0.0.1:PORT] [--tracks agent-1.csv] \\
            [--units N] [--seed N] [--speedup X]

    The vehicle is any MAVLink autopilot reachable over UDP (the agent sends first, as pymavlink's
    ``udpout`` does). The controller runs at ``controller.rate_hz`` of wall time × speedup (the
    scenario's unless ``--speedup`` is given: 1 against a vehicle that flies in real time).
    """
    import argparse
    import csv
    import selectors
    import sys

    from swarmlink.adapters.can.bus import open_bus, shutdown
    from swarmlink.adapters.mavlink.transport import UdpTransport
    from swarmlink.errors import SwarmlinkError
    from swarmlink.procutil import add_scenario_args, scenario_from, stop_flag
    from swarmlink.swarm import agent_config

    def hostport(text: str) -> tuple[str, int]:
        host, _, port = text.rpartition(":")
        return host or "127.0.0.1", int(port)

    p = argparse.ArgumentParser(
        prog="swarmlink-agent",
        description=main.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_scenario_args(p)
    p.add_argument(
        "--unit", type=int, required=True, help="0-based unit index (system id = unit + 1)"
    )
    p.add_argument(
        "--vehicle", type=hostport, required=True, help="HOST:PORT of the vehicle's MAVLink"
    )
    p.add_argument("--hub", type=hostport, default=None, help="HOST:PORT of the swarm hub")
    p.add_argument("--bus", default=None, help="python-can bus spec of the radio layer")
    p.add_argument("--tracks", default=None, help="write one CSV row per controller tick here")
    args = p.parse_args(argv)
    try:
        scn = scenario_from(args)
        agent = Agent(agent_config(scn, args.unit, scn.formation_areas()))
        veh, swarm_udp = UdpTransport(), UdpTransport()
        bus = open_bus(args.bus, receive=()) if args.bus else None  # it only sends
    except (SwarmlinkError, ValueError, OSError) as err:
        print(f"swarmlink-agent: {err}", file=sys.stderr)
        return 2
    should_stop = stop_flag()
    clock = VehicleTime(agent, scn.speedup)
    sel = selectors.DefaultSelector()
    sel.register(veh.fileno(), selectors.EVENT_READ, "vehicle")
    sel.register(swarm_udp.fileno(), selectors.EVENT_READ, "swarm")
    tracks = open(args.tracks, "w", newline="") if args.tracks else None
    writer = csv.writer(tracks) if tracks else None
    if writer:
        writer.writerow(TRACK_FIELDS)
    dt = agent.cfg.dt_s
    next_tick = 0.0
    next_hello = 0.0
    print(f"swarmlink-agent unit={args.unit} sysid={agent.cfg.system_id}", flush=True)
    try:
        while not should_stop():
            # until the vehicle's first fix there is no clock to tick on: block, do not spin
            wait_s = 0.05 if agent.own is None else max(0.0, (next_tick - clock()) / scn.speedup)
            for key, _ in sel.select(timeout=min(wait_s, 0.05)):
                t = veh if key.data == "vehicle" else swarm_udp
                while (got := t.recv(timeout_s=0)) is not None:
                    (agent.on_vehicle if key.data == "vehicle" else agent.on_swarm)(got[0], clock())
            now = clock()
            wall = time.monotonic()
            if wall >= next_hello:  # keeps us a known peer of the vehicle
                veh.send(agent._heartbeat(), args.vehicle)
                next_hello = wall + 1.0 / scn.speedup
            if agent.own is None or now < next_tick:
                continue
            next_tick += dt
            if next_tick <= now:  # late: the next tick a period from now, not at once
                next_tick = now + dt
            out = agent.tick(now)
            for data in out.to_vehicle:
                veh.send(data, args.vehicle)
            if args.hub is not None:
                for data in out.to_swarm:
                    swarm_udp.send(data, args.hub)
            if bus is not None:
                for m in out.to_can:
                    try:
                        bus.send(m)
                    except Exception as err:  # a dead bus must not stop the controller
                        print(f"swarmlink-agent: CAN send failed: {err}", file=sys.stderr)
                        shutdown(bus)
                        bus = None
                        break
            if writer and out.record is not None:
                writer.writerow(track_row(out.record))
    finally:
        if tracks:
            tracks.close()
        if bus is not None:
            shutdown(bus)
        veh.close()
        swarm_udp.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
