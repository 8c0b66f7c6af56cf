"""The vehicle's MAVLink 2 face, sans-I/O (h11 style): datagrams + peer + sim time in, events and
packets out. Sockets and clocks live in :mod:`sitl.node` and :mod:`sitl.cli`.

What it speaks (issue 4, item 3):

* streams, scheduled on sim time: HEARTBEAT 1 Hz, GLOBAL_POSITION_INT 10 Hz, ATTITUDE 10 Hz,
  SYS_STATUS 1 Hz (``errors_comm`` = rejected input), EXTENDED_SYS_STATE 1 Hz, SYSTEM_TIME 1 Hz,
  HOME_POSITION every 5 s; TIMESYNC answered; STATUSTEXT at touchdown;
* COMMAND_LONG / COMMAND_INT: SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
  REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION, DO_CHANGE_SPEED (guided airspeed), and
  :data:`MAV_CMD_SIM_STEP` (lock-step);
  everything else gets MAV_RESULT_UNSUPPORTED -- every command addressed to us gets a COMMAND_ACK;
* SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (position-only -> orbit the point, velocity-only ->
  track the course; altitude and z velocity ignored: a glider cannot hold height) and
  SET_ATTITUDE_TARGET (roll and pitch from the quaternion; yaw ignored);
* the parameter protocol over :data:`PARAMS`.

Bad input never raises: undecodable bytes count in ``rx_rejected`` (one parser per peer; logged at
most once per sim second so a flood cannot flood the log; reported as SYS_STATUS.errors_comm),
unusable setpoints in ``setpoints_rejected`` (each logged with the peer and the reason; the last
good setpoint stays in force until its timeout).
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.errors import ParameterError
from swarmlink.laws.geo import LocalFrame
from swarmlink.parts.vehicle.autopilot import (
    SPEED_MAX_M_S,
    AircraftState,
    AttitudeSetpoint,
    Mode,
    PositionSetpoint,
    Setpoint,
    VelocitySetpoint,
    check_setpoint,
)

log = logging.getLogger(__name__)

Peer = Hashable

# Lock-step command (first user command id of MAVLink's common set): param1 = sim time (s) to run
# to. The SITL ACKs it (MAV_RESULT_ACCEPTED) once its simulation has reached that time.
MAV_CMD_SIM_STEP = mavlink.MAV_CMD_USER_1

DEFAULT_INTERVALS_S: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,  # MAVLink heartbeat rule: 1 Hz
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,  # issue 4: 10 Hz default
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
}
MIN_INTERVAL_S = 0.01  # fastest stream: one message per FDM tick at 100 Hz
ONE_SHOT_IDS = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

# Sensors we simulate perfectly (SYS_STATUS bitmasks, MAV_SYS_STATUS_SENSOR)
_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
)
_CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
_POS_XY_IGNORE = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
)
_VEL_XY_IGNORE = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
)


# HEARTBEAT.custom_mode in ArduPlane's numbering (ArduPlane mode.h), because ground stations name a
# fixed wing's custom mode that way: GUIDED while a setpoint is in force, CIRCLE in failsafe,
# MANUAL (disarmed) once landed.
CUSTOM_MODE = {
    Mode.FAILSAFE: 1,  # CIRCLE
    Mode.VELOCITY: 15,  # GUIDED
    Mode.ATTITUDE: 15,
    Mode.POSITION: 15,
    Mode.LANDED: 0,  # MANUAL
}


@dataclass(frozen=True)
class ParamSpec:
    default: float
    lo: float
    hi: float
    doc: str


PARAMS: dict[str, ParamSpec] = {
    "SP_TIMEOUT_S": ParamSpec(1.0, 0.1, 60.0, "no setpoint for this long (sim s) -> failsafe"),
    "ORBIT_RADIUS_M": ParamSpec(30.0, 1.0, 10000.0, "orbit radius of position and failsafe modes"),
    "BANK_MAX_DEG": ParamSpec(45.0, 5.0, 60.0, "bank limit"),
}


@dataclass(frozen=True)
class VehicleTelemetry:
    """One instant of the flight, as the MAVLink face reports it."""

    time_s: float  # simulation time since boot
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level
    state: AircraftState  # local NED about home, attitude, rates, airspeed
    mode: Mode
    landed: bool


@dataclass(frozen=True)
class SetpointReceived:
    setpoint: Setpoint
    peer: Peer


@dataclass(frozen=True)
class StepRequested:
    """Lock-step: run the simulation to ``t_s`` and then call :meth:`VehicleEndpoint.ack`."""

    t_s: float
    peer: Peer
    source_system: int
    source_component: int


@dataclass(frozen=True)
class ParamChanged:
    name: str
    value: float


@dataclass(frozen=True)
class SpeedChanged:
    """MAV_CMD_DO_CHANGE_SPEED: the airspeed position guidance flies (failsafe keeps best glide)."""

    airspeed_m_s: float


Event = SetpointReceived | StepRequested | ParamChanged | SpeedChanged


def quaternion_to_roll_pitch(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Roll and pitch (rad) of a unit quaternion, aerospace ZYX convention."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


class VehicleEndpoint:
    """MAVLink 2 endpoint of one vehicle (system ``system_id``, component 1 = autopilot)."""

    def __init__(
        self,
        system_id: int,
        home: tuple[float, float, float],
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        unix_epoch_s: float = 0.0,
        max_peers: int = 32,
    ):
        self.encoder = Encoder(system_id, component_id)
        self.system_id = system_id
        self.component_id = component_id
        self.home = home  # lat_deg, lon_deg, alt_m AMSL (the ground under the release point)
        self.home_frame = LocalFrame(*home)
        self.unix_epoch_s = unix_epoch_s  # SYSTEM_TIME = epoch + sim time (0 keeps fast mode pure)
        self.max_peers = max_peers
        self.params = {name: spec.default for name, spec in PARAMS.items()}
        self.intervals_s = dict(DEFAULT_INTERVALS_S)
        self._due_s = dict.fromkeys(self.intervals_s, 0.0)
        self._parsers: OrderedDict[Peer, DatagramParser] = OrderedDict()
        self._known: OrderedDict[Peer, None] = OrderedDict()  # peers that sent a good message
        self._out: list[bytes] = []
        self._last: VehicleTelemetry | None = None
        self._now_s = 0.0
        self.rx_rejected = 0
        self.setpoints_rejected = 0
        self.handler_errors = 0
        self._log_budget_s = -math.inf

    # -- input ----------------------------------------------------------------------------------

    @property
    def peers(self) -> list[Peer]:
        """Peers that have sent us at least one valid MAVLink message (answered, newest last)."""
        return list(self._known)

    def receive(self, data: bytes, peer: Peer, now_s: float) -> list[Event]:
        """Feed one datagram from ``peer`` at sim time ``now_s``; never raises on bad bytes."""
        self._now_s = now_s
        parser = self._parsers.get(peer)
        if parser is None:
            parser = self._parsers[peer] = DatagramParser()
            if len(self._parsers) > self.max_peers:
                self._parsers.popitem(last=False)
        else:
            self._parsers.move_to_end(peer)
        before = parser.rejected
        msgs = parser.feed(data)
        if parser.rejected != before:
            self.rx_rejected += parser.rejected - before
            self._warn(f"rejected input from {peer!r}: {parser.last_error} "
                       f"(total rejected {self.rx_rejected})")
        events: list[Event] = []
        for msg in msgs:
            self._known[peer] = None
            self._known.move_to_end(peer)
            if len(self._known) > self.max_peers:
                self._known.popitem(last=False)
            try:
                self._handle(msg, peer, events)
            except Exception as err:  # a handler bug must not take the vehicle down
                self.handler_errors += 1
                log.exception("error handling %s from %r: %s", msg.get_type(), peer, err)
        return events

    def _warn(self, text: str) -> None:
        """Log at most once per sim second, so a flood cannot flood the log."""
        if self._now_s >= self._log_budget_s:
            log.warning(text)
            self._log_budget_s = self._now_s + 1.0

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.component_id)

    def _handle(self, msg: mavlink.MAVLink_message, peer: Peer, events: list[Event]) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg.target_system, msg.target_component):
                self._command(msg, peer, events)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and self._for_us(msg.target_system):
            self._setpoint(self._local_ned(msg), msg, peer, events)
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT" and self._for_us(msg.target_system):
            self._setpoint(self._global_int(msg), msg, peer, events)
        elif kind == "SET_ATTITUDE_TARGET" and self._for_us(msg.target_system):
            self._setpoint(self._attitude(msg), msg, peer, events)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self._send(mavlink.MAVLink_timesync_message(int(self._now_s * 1e9), msg.ts1))
        elif kind == "PARAM_REQUEST_LIST" and self._for_us(msg.target_system):
            for index in range(len(self.params)):
                self._send_param(index)
        elif kind == "PARAM_REQUEST_READ" and self._for_us(msg.target_system):
            self._param_read(msg)
        elif kind == "PARAM_SET" and self._for_us(msg.target_system):
            self._param_set(msg, peer, events)

    # -- setpoints ------------------------------------------------------------------------------

    def _setpoint(
        self,
        parsed: Setpoint | str,
        msg: mavlink.MAVLink_message,
        peer: Peer,
        events: list[Event],
    ) -> None:
        why = parsed if isinstance(parsed, str) else check_setpoint(parsed)
        if why is not None:
            self.setpoints_rejected += 1
            log.warning("rejected %s from %r: %s (last good setpoint kept)",
                        msg.get_type(), peer, why)
            return
        assert not isinstance(parsed, str)
        events.append(SetpointReceived(parsed, peer))

    def _local_ned(self, msg: mavlink.MAVLink_message) -> Setpoint | str:
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            return f"coordinate_frame {msg.coordinate_frame} (only MAV_FRAME_LOCAL_NED about home)"
        return self._from_mask(msg.type_mask, (msg.x, msg.y), (msg.vx, msg.vy))

    def _global_int(self, msg: mavlink.MAVLink_message) -> Setpoint | str:
        if msg.coordinate_frame not in _GLOBAL_FRAMES:
            return f"coordinate_frame {msg.coordinate_frame} is not a global frame"
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        ne: tuple[float, float] | None = None
        if not msg.type_mask & _POS_XY_IGNORE:
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                return f"lat/lon {lat}, {lon} out of range"
            e, n, _ = self.home_frame.to_local(lat, lon, self.home[2])
            ne = (float(n), float(e))
        return self._from_mask(msg.type_mask, ne, (msg.vx, msg.vy))

    @staticmethod
    def _from_mask(
        type_mask: int,
        ne: tuple[float, float] | None,
        v_ne: tuple[float, float],
    ) -> Setpoint | str:
        if not type_mask & _POS_XY_IGNORE and ne is not None:
            return PositionSetpoint(float(ne[0]), float(ne[1]))
        if not type_mask & _VEL_XY_IGNORE:
            return VelocitySetpoint(float(v_ne[0]), float(v_ne[1]))
        return f"type_mask 0x{type_mask:04x} uses neither x/y position nor vx/vy velocity"

    @staticmethod
    def _attitude(msg: mavlink.MAVLink_message) -> Setpoint | str:
        if msg.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            return "type_mask ignores the attitude (body rates alone are not supported)"
        q = [float(v) for v in msg.q]
        if not all(math.isfinite(v) for v in q):
            return f"non-finite quaternion {q}"
        norm = math.sqrt(sum(v * v for v in q))
        if not 0.9 <= norm <= 1.1:
            return f"quaternion norm {norm:.3f} is not 1"
        roll, pitch = quaternion_to_roll_pitch(*(v / norm for v in q))
        return AttitudeSetpoint(roll, pitch)

    # -- commands -------------------------------------------------------------------------------

    def ack(self, command: int, result: int, target_system: int, target_component: int) -> None:
        """Queue a COMMAND_ACK (the process calls it for :class:`StepRequested`)."""
        self._send(
            mavlink.MAVLink_command_ack_message(
                command, result, 0, 0, target_system, target_component
            )
        )

    def _command(self, msg: mavlink.MAVLink_message, peer: Peer, events: list[Event]) -> None:
        cmd = msg.command
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        result = mavlink.MAV_RESULT_ACCEPTED
        p1, p2 = msg.param1, msg.param2
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(p1, p2)
        elif cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            result = self._get_interval(p1)
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = self._request(p1)
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = self._request(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        elif cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            result = self._request(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        elif cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            # param1 speed type (0 airspeed, 1 ground speed: a glider in still air flies both the
            # same), param2 the speed in m/s, -1 = no change (MAVLink common.xml)
            if p1 in (0, 1) and p2 == -1:
                pass
            elif p1 in (0, 1) and math.isfinite(p2) and 0 < p2 <= SPEED_MAX_M_S:
                events.append(SpeedChanged(float(p2)))
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif cmd == MAV_CMD_SIM_STEP:
            if math.isfinite(p1) and p1 >= 0.0:
                events.append(StepRequested(float(p1), peer, *src))
                return  # the process ACKs once the simulation has reached p1
            result = mavlink.MAV_RESULT_DENIED
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.ack(cmd, result, *src)

    def _msg_id(self, value: float) -> int | None:
        if not math.isfinite(value) or value != int(value):
            return None
        msg_id = int(value)
        if msg_id in self.intervals_s or msg_id in ONE_SHOT_IDS:
            return msg_id
        return None

    def _set_interval(self, p1: float, p2: float) -> int:
        msg_id = self._msg_id(p1)
        if msg_id is None or msg_id in ONE_SHOT_IDS or not math.isfinite(p2):
            return mavlink.MAV_RESULT_DENIED
        if p2 == -1:
            self.intervals_s[msg_id] = 0.0
        elif p2 == 0:
            self.intervals_s[msg_id] = DEFAULT_INTERVALS_S[msg_id]
        elif p2 > 0:
            self.intervals_s[msg_id] = max(MIN_INTERVAL_S, p2 * 1e-6)
        else:
            return mavlink.MAV_RESULT_DENIED
        self._due_s[msg_id] = self._now_s  # first one at the next poll, then every interval
        return mavlink.MAV_RESULT_ACCEPTED

    def _get_interval(self, p1: float) -> int:
        msg_id = self._msg_id(p1)
        if msg_id is None or msg_id in ONE_SHOT_IDS:
            return mavlink.MAV_RESULT_DENIED
        interval = self.intervals_s[msg_id]
        self._send(mavlink.MAVLink_message_interval_message(
            msg_id, round(interval * 1e6) if interval > 0 else -1))
        return mavlink.MAV_RESULT_ACCEPTED

    def _request(self, p1: float) -> int:
        msg_id = self._msg_id(p1)
        if msg_id is None:
            return mavlink.MAV_RESULT_DENIED
        if self._last is None:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        self._send(self._build(msg_id, self._last))
        return mavlink.MAV_RESULT_ACCEPTED

    # -- parameters -----------------------------------------------------------------------------

    def _send_param(self, index: int) -> None:
        name = list(self.params)[index]
        self._send(mavlink.MAVLink_param_value_message(
            name.encode(), self.params[name], mavlink.MAV_PARAM_TYPE_REAL32,
            len(self.params), index))

    def _param_read(self, msg: mavlink.MAVLink_message) -> None:
        names = list(self.params)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send_param(msg.param_index)
            return
        name = _param_name(msg.param_id)
        if name in self.params:
            self._send_param(names.index(name))

    def _param_set(self, msg: mavlink.MAVLink_message, peer: Peer, events: list[Event]) -> None:
        name = _param_name(msg.param_id)
        spec = PARAMS.get(name)
        if spec is None:
            log.warning("PARAM_SET of unknown parameter %r from %r", name, peer)
            return
        value = float(msg.param_value)
        if not (math.isfinite(value) and spec.lo <= value <= spec.hi):
            log.warning("PARAM_SET %s=%r from %r outside [%g, %g]; kept %g",
                        name, value, peer, spec.lo, spec.hi, self.params[name])
        else:
            self.params[name] = value
            events.append(ParamChanged(name, value))
        self._send_param(list(self.params).index(name))  # the reply carries the value in force

    # -- output ---------------------------------------------------------------------------------

    def _send(self, msg: mavlink.MAVLink_message) -> None:
        self._out.append(self.encoder.pack(msg))

    def data_to_send(self) -> list[bytes]:
        """Packets queued since the last call (each is one datagram), oldest first."""
        out, self._out = self._out, []
        return out

    def next_due_s(self) -> float:
        """Sim time of the next scheduled stream message (inf if every stream is off)."""
        due = [self._due_s[i] for i, dt in self.intervals_s.items() if dt > 0.0]
        return min(due) if due else math.inf

    def poll(self, telemetry: VehicleTelemetry) -> None:
        """Emit every stream that is due at ``telemetry.time_s``."""
        self._last = telemetry
        t = telemetry.time_s
        self._now_s = t
        for msg_id, interval in self.intervals_s.items():
            if interval <= 0.0 or self._due_s[msg_id] > t + 1e-9:
                continue
            self._send(self._build(msg_id, telemetry))
            due = self._due_s[msg_id] + interval
            self._due_s[msg_id] = due if due > t else t + interval

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE) -> None:
        if len(text) > 50:
            raise ParameterError(f"STATUSTEXT is at most 50 characters: {text!r}")
        self._send(mavlink.MAVLink_statustext_message(severity, text.encode(), 0, 0))

    def touchdown(self, telemetry: VehicleTelemetry) -> None:
        """Report ground contact now: STATUSTEXT with the point, then the landed state."""
        self._last = telemetry
        self.statustext(
            f"touchdown {telemetry.lat_deg:.7f},{telemetry.lon_deg:.7f} {telemetry.alt_m:.1f}m"
        )
        self._send(self._build(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, telemetry))
        self._send(self._build(mavlink.MAVLINK_MSG_ID_HEARTBEAT, telemetry))

    def _build(self, msg_id: int, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        s = tm.state
        boot_ms = int(tm.time_s * 1000.0) & 0xFFFFFFFF
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat(tm)
        if msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return mavlink.MAVLink_global_position_int_message(
                boot_ms,
                round(tm.lat_deg * 1e7),
                round(tm.lon_deg * 1e7),
                round(tm.alt_m * 1000.0),
                round((tm.alt_m - self.home[2]) * 1000.0),
                _i16(s.v_north_m_s * 100.0),
                _i16(s.v_east_m_s * 100.0),
                _i16(s.v_down_m_s * 100.0),
                round(math.degrees(s.yaw_rad) * 100.0) % 36000,
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return mavlink.MAVLink_attitude_message(
                boot_ms, s.roll_rad, s.pitch_rad, s.yaw_rad,
                s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s,
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            return mavlink.MAVLink_sys_status_message(
                _SENSORS, _SENSORS, _SENSORS, 0, 0xFFFF, -1, -1, 0,
                min(self.rx_rejected, 0xFFFF), 0, 0, 0, 0,
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = (
                mavlink.MAV_LANDED_STATE_ON_GROUND if tm.landed
                else mavlink.MAV_LANDED_STATE_IN_AIR
            )
            return mavlink.MAVLink_extended_sys_state_message(
                mavlink.MAV_VTOL_STATE_UNDEFINED, landed
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_SYSTEM_TIME:
            return mavlink.MAVLink_system_time_message(
                round((self.unix_epoch_s + tm.time_s) * 1e6), boot_ms
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = self.home
            return mavlink.MAVLink_home_position_message(
                round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(tm.time_s * 1e6),
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAVLink_autopilot_version_message(
                _CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.system_id
            )
        raise ParameterError(f"no builder for message id {msg_id}")

    def _heartbeat(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if tm.landed:
            status = mavlink.MAV_STATE_STANDBY
        else:
            base |= (
                mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            )
            status = (
                mavlink.MAV_STATE_CRITICAL if tm.mode is Mode.FAILSAFE
                else mavlink.MAV_STATE_ACTIVE
            )
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, base, CUSTOM_MODE[tm.mode],
            status, 3,
        )


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.rstrip("\x00")
