"""The vehicle's MAVLink 2 face, sans-I/O (h11 style): datagrams + peer + sim time in, events and
packets out. The clock lives in :mod:`~swarmlink.parts.vehicle.node`, the socket in
:mod:`~swarmlink.parts.vehicle.loop`.

What it speaks:

* streams, scheduled on sim time: HEARTBEAT 1 Hz, GLOBAL_POSITION_INT 10 Hz, ATTITUDE 10 Hz,
  SYS_STATUS 1 Hz (``errors_comm`` = rejected input), EXTENDED_SYS_STATE 1 Hz, SYSTEM_TIME 1 Hz,
  HOME_POSITION every 5 s; TIMESYNC answered; STATUSTEXT at touchdown;
  GPS_RAW_INT and VFR_HUD 1 Hz; the battery is absent (SYS_STATUS: no battery sensor,
  UINT16_MAX volts, −1 current and remaining, as MAVLink says for "not sent");
* COMMAND_LONG / COMMAND_INT: SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
  REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION, DO_CHANGE_SPEED (guided airspeed, inside
  the envelope, else DENIED), ``MAV_CMD_SIM_STEP`` (lock-step,
  :mod:`swarmlink.adapters.mavlink.messages`), and ArduPlane's flight commands
  (:mod:`~swarmlink.parts.vehicle.modes`): DO_SET_MODE, COMPONENT_ARM_DISARM, DO_REPOSITION,
  NAV_LAND, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH; everything else gets MAV_RESULT_UNSUPPORTED --
  every command addressed to us gets a COMMAND_ACK; SET_MODE (ACKed as command 11, as ArduPilot
  does); MISSION_ITEM(_INT) with ``current = 2`` (a guided goto, MISSION_ACK), no missions
  otherwise (MISSION_REQUEST_LIST gets a count of 0, an upload MISSION_ACK UNSUPPORTED);
* SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED; LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED
  and BODY_FRD about where the glider is, the body ones turned by its heading) / _GLOBAL_INT
  (position-only -> orbit the point, velocity-only -> track the course; altitude and z velocity
  ignored: a glider cannot hold height) and SET_ATTITUDE_TARGET (roll and pitch from the
  quaternion; yaw ignored), obeyed from whoever flies the glider in its mode;
* the parameter protocol over :data:`PARAMS`.

Bad input never raises: undecodable bytes count in ``rx_rejected`` (one parser per peer; reported
as SYS_STATUS.errors_comm, which saturates at 65 535 as a uint16 must: the exact count is in
:meth:`VehicleEndpoint.rejections`), unusable setpoints in ``setpoints_rejected`` (the last good
setpoint stays in force until its timeout), refused commands in ``commands_refused``. Each kind is
logged at most once per sim second, with the count it stands for (:mod:`swarmlink.parts.ratelog`).
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, Signing, mavlink
from swarmlink.adapters.mavlink.messages import (
    MAV_CMD_SIM_STEP,
    XY_POSITION_IGNORED,
    XY_VELOCITY_IGNORED,
    AttitudeTarget,
    PositionTarget,
    touchdown_text,
)
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws.geo import LocalFrame
from swarmlink.parts.ratelog import RateLimitedLog, template
from swarmlink.parts.vehicle.autopilot import (
    SPEED_MAX_M_S,
    AttitudeSetpoint,
    PositionSetpoint,
    Setpoint,
    VelocitySetpoint,
    check_setpoint,
)
from swarmlink.parts.vehicle.modes import SETTABLE, Control, FlightMode
from swarmlink.parts.vehicle.reports import (
    DEFAULT_INTERVALS_S,
    MIN_INTERVAL_S,
    ONE_SHOT_IDS,
    Reports,
    VehicleTelemetry,
)

log = logging.getLogger(__name__)

Peer = Hashable

_GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
#: local frames about the glider's position, and whether x/y are along its heading (body) or N/E
_OFFSET_FRAMES = {
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED: False,
    mavlink.MAV_FRAME_BODY_NED: True,
    mavlink.MAV_FRAME_BODY_OFFSET_NED: True,
    mavlink.MAV_FRAME_BODY_FRD: True,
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
    "FINAL_GLIDE": ParamSpec(1.0, 0.0, 1.0, "1: land on a position target by a final glide; "
                             "0: circle it down to the ground"),
}


def param_problem(name: str, value: float) -> str | None:
    """Why ``name`` cannot be set to ``value`` (None: it can)."""
    spec = PARAMS.get(name)
    if spec is None:
        return f"unknown parameter {name!r} (this SITL has {', '.join(PARAMS)})"
    if not (math.isfinite(value) and spec.lo <= value <= spec.hi):
        return f"{name}={value!r} outside [{spec.lo:g}, {spec.hi:g}]"
    return None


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


@dataclass(frozen=True)
class ModeSet:
    """Fly ``mode``; ``target_ne`` (north, east m about home) is the point to circle, None: where
    the glider is (RTL: home)."""

    mode: FlightMode
    target_ne: tuple[float, float] | None = None


Event = SetpointReceived | StepRequested | ParamChanged | SpeedChanged | ModeSet


class VehicleEndpoint:
    """MAVLink 2 endpoint of one vehicle (system ``system_id``, component 1 = autopilot)."""

    def __init__(
        self,
        system_id: int,
        home: tuple[float, float, float],
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        unix_epoch_s: float = 0.0,
        max_peers: int = 32,
        signing: Signing | None = None,
        airspeed_limits_m_s: tuple[float, float] = (0.0, SPEED_MAX_M_S),
    ):
        self.encoder = Encoder(system_id, component_id, signing, unix_s=unix_epoch_s)
        self.signing = signing  # every peer's packets must carry it; ours are signed with it
        self.system_id = system_id
        self.component_id = component_id
        self.home = home  # lat_deg, lon_deg, alt_m AMSL (the ground under the release point)
        self.home_frame = LocalFrame(*home)
        self.control = Control()
        self.reports = Reports(system_id, home, unix_epoch_s, control=self.control)
        self.airspeed_limits_m_s = airspeed_limits_m_s  # DO_CHANGE_SPEED inside these
        self.max_peers = max_peers
        self.params = {name: spec.default for name, spec in PARAMS.items()}
        self.intervals_s = dict(DEFAULT_INTERVALS_S)
        self._due_s = dict.fromkeys(self.intervals_s, 0.0)
        self._next_due_s: float | None = None  # min of the due times (None: to be found again)
        self._parsers: OrderedDict[Peer, DatagramParser] = OrderedDict()
        self._known: OrderedDict[Peer, None] = OrderedDict()  # peers that sent a good message
        self._out: list[bytes] = []
        self._last: VehicleTelemetry | None = None
        self._now_s = 0.0
        self.setpoints_rejected = 0
        self.bad_signatures = 0  # of rx_rejected: unsigned, wrongly signed or replayed packets
        self.handler_errors = 0
        #: commands refused for who sent them or what they asked (SIM_STEP: foreign, past horizon)
        self.commands_refused: dict[str, int] = {}
        self.log = RateLimitedLog(log)

    @property
    def rx_rejected(self) -> int:
        """Datagram pieces that did not decode (SYS_STATUS.errors_comm)."""
        return self.reports.rx_rejected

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
            parser = self._parsers[peer] = DatagramParser(self.signing)
            if len(self._parsers) > self.max_peers:
                self._parsers.popitem(last=False)
        else:
            self._parsers.move_to_end(peer)
        before, unsigned = parser.rejected, parser.bad_signatures
        msgs = parser.feed(data)
        self.bad_signatures += parser.bad_signatures - unsigned
        if parser.rejected != before:
            self.reports.rx_rejected += parser.rejected - before
            self.log.warn("undecodable", now_s, f"rejected input from {peer!r}: "
                          f"{parser.last_error} (total rejected {self.rx_rejected})")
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

    def refuse(self, kind: str, text: str) -> None:
        """Count a refused command by ``kind`` and say so (rate-limited)."""
        self.commands_refused[kind] = self.commands_refused.get(kind, 0) + 1
        self.log.warn(kind, self._now_s, f"{text} (refused {self.commands_refused[kind]} so far)")

    def rejections(self) -> dict[str, int]:
        """Everything refused so far, by kind: what ``--counters`` writes at exit."""
        return {"undecodable": self.rx_rejected - self.bad_signatures,
                "bad_signature": self.bad_signatures, "setpoints": self.setpoints_rejected,
                "handler_errors": self.handler_errors, **self.commands_refused}

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.component_id)

    def _handle(self, msg: mavlink.MAVLink_message, peer: Peer, events: list[Event]) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg.target_system, msg.target_component):
                self._command(msg, peer, events)
        elif kind == "SET_MODE" and msg.target_system == self.system_id:
            result = self._set_mode(msg.base_mode, msg.custom_mode, msg.get_srcSystem(), events)
            self.ack(mavlink.MAVLINK_MSG_ID_SET_MODE, result, msg.get_srcSystem(),
                     msg.get_srcComponent())
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_COUNT", "MISSION_REQUEST_LIST") \
                and self._for_us(msg.target_system, msg.target_component):
            self._mission(msg, events)
        elif kind == "SETUP_SIGNING":  # the key is given at start, as ArduPilot takes it over USB
            self.refuse("setup_signing", f"SETUP_SIGNING from {peer!r} refused: the signing key "
                        "is set when the SITL starts, not over the link")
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
        src = msg.get_srcSystem()
        if not self.control.obeys_setpoints_from(src):
            holder = "nobody's" if self.control.station is None else f"system {self.control.station}'s"
            self.refuse("setpoint_not_in_control",
                        f"{msg.get_type()} from system {src} ({peer!r}) ignored: in "
                        f"{self.control.mode.name} the glider obeys {holder} setpoints")
            return
        why = parsed if isinstance(parsed, str) else check_setpoint(parsed)
        if why is not None:
            self.setpoints_rejected += 1
            self.log.warn(f"{msg.get_type()}: {template(why)}", self._now_s,
                          f"rejected {msg.get_type()} from {peer!r}: {why} (last good setpoint kept)")
            return
        assert not isinstance(parsed, str)
        events.append(SetpointReceived(parsed, peer))

    def _local_ned(self, msg: mavlink.MAVLink_message) -> Setpoint | str:
        frame = msg.coordinate_frame
        if frame == mavlink.MAV_FRAME_LOCAL_NED:
            return self._from_mask(msg.type_mask, (msg.x, msg.y), (msg.vx, msg.vy))
        if frame not in _OFFSET_FRAMES:
            return (f"coordinate_frame {frame}: expected LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, "
                    "BODY_OFFSET_NED or BODY_FRD")
        if self._last is None:
            return f"coordinate_frame {frame} is about the glider, whose position is not known yet"
        s = self._last.state
        yaw = s.yaw_rad if _OFFSET_FRAMES[frame] else 0.0
        dn, de = _turn(msg.x, msg.y, yaw)
        return self._from_mask(msg.type_mask, (s.north_m + dn, s.east_m + de),
                               _turn(msg.vx, msg.vy, yaw))

    def _global_int(self, msg: mavlink.MAVLink_message) -> Setpoint | str:
        target = PositionTarget.from_mavlink(msg)
        if target.frame not in _GLOBAL_FRAMES:
            return f"coordinate_frame {target.frame} is not a global frame"
        ne: tuple[float, float] | None = None
        if target.uses_position:
            if not target.in_range:
                return f"lat/lon {target.lat_deg}, {target.lon_deg} out of range"
            e, n, _ = self.home_frame.to_local(target.lat_deg, target.lon_deg, self.home[2])
            ne = (float(n), float(e))
        return self._from_mask(target.type_mask, ne, (target.v_north_m_s, target.v_east_m_s))

    @staticmethod
    def _from_mask(
        type_mask: int,
        ne: tuple[float, float] | None,
        v_ne: tuple[float, float],
    ) -> Setpoint | str:
        if not type_mask & XY_POSITION_IGNORED and ne is not None:
            return PositionSetpoint(float(ne[0]), float(ne[1]))
        if not type_mask & XY_VELOCITY_IGNORED:
            return VelocitySetpoint(float(v_ne[0]), float(v_ne[1]))
        return f"type_mask 0x{type_mask:04x} uses neither x/y position nor vx/vy velocity"

    @staticmethod
    def _attitude(msg: mavlink.MAVLink_message) -> Setpoint | str:
        try:
            roll, pitch = AttitudeTarget.from_mavlink(msg).roll_pitch()
        except ProtocolError as err:
            return str(err)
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
            lo, hi = self.airspeed_limits_m_s
            if p1 in (0, 1) and p2 == -1:
                pass
            elif p1 in (0, 1) and math.isfinite(p2) and 0 < p2 and lo <= p2 <= hi:
                events.append(SpeedChanged(float(p2)))
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(p1, p2, src[0], events)
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm(p1)
        elif cmd in (mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_CMD_NAV_LAND,
                     mavlink.MAV_CMD_NAV_LOITER_UNLIM):
            point = self._command_point(msg)
            mode = FlightMode.LOITER if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM else FlightMode.GUIDED
            if isinstance(point, str) or (point is None and cmd == mavlink.MAV_CMD_DO_REPOSITION):
                result = mavlink.MAV_RESULT_DENIED  # out of range, or a reposition to nowhere
            else:
                result = self._enter(mode, src[0], events, point)
        elif cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._enter(FlightMode.RTL, src[0], events)
        elif cmd == MAV_CMD_SIM_STEP:
            if math.isfinite(p1) and p1 >= 0.0:
                events.append(StepRequested(float(p1), peer, *src))
                return  # the process ACKs once the simulation has reached p1
            result = mavlink.MAV_RESULT_DENIED
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.ack(cmd, result, *src)

    # -- flight modes (modes.py) -----------------------------------------------------------------

    @property
    def landed(self) -> bool:
        return self._last is not None and self._last.landed

    def _set_mode(self, base_mode: float, custom_mode: float, by: int, events: list[Event]) -> int:
        if not int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED  # only ArduPlane's custom modes mean anything here
        if custom_mode not in {int(m) for m in SETTABLE}:
            return mavlink.MAV_RESULT_DENIED
        return self._enter(FlightMode(int(custom_mode)), by, events)

    def _enter(self, mode: FlightMode, by: int, events: list[Event],
               target_ne: tuple[float, float] | None = None) -> int:
        if self.landed:
            return mavlink.MAV_RESULT_DENIED  # on the ground a glider flies no mode
        self.control.set(mode, by, self._now_s)
        events.append(ModeSet(mode, target_ne))
        return mavlink.MAV_RESULT_ACCEPTED

    def _arm(self, p1: float) -> int:
        """A released glider is armed (its autopilot flies it) until it lands, and then disarmed:
        arming in flight and disarming on the ground change nothing; the others cannot be done."""
        if p1 == 1:
            return mavlink.MAV_RESULT_DENIED if self.landed else mavlink.MAV_RESULT_ACCEPTED
        if p1 == 0:
            return mavlink.MAV_RESULT_ACCEPTED if self.landed else mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_DENIED

    def _command_point(self, msg: mavlink.MAVLink_message) -> tuple[float, float] | str | None:
        """The north/east point of a command's lat/lon (param5/6; COMMAND_INT x/y in 1e-7°): None
        when it gives none (NaN, or both 0), "bad" when it is out of range."""
        if msg.get_type() == "COMMAND_INT":
            if msg.x == 0 and msg.y == 0:
                return None
            lat, lon = msg.x * 1e-7, msg.y * 1e-7
        else:
            lat, lon = msg.param5, msg.param6
            if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
                return None
        return self._north_east(lat, lon)

    def _north_east(self, lat: float, lon: float) -> tuple[float, float] | str:
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return "bad"
        e, n, _ = self.home_frame.to_local(lat, lon, self.home[2])
        return float(n), float(e)

    def _mission(self, msg: mavlink.MAVLink_message, events: list[Event]) -> None:
        """No missions; a MISSION_ITEM with ``current = 2`` is a guided goto (ArduPilot's rule)."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if kind == "MISSION_REQUEST_LIST":
            self._send(mavlink.MAVLink_mission_count_message(*src, 0, msg.mission_type))
            return
        result = mavlink.MAV_MISSION_UNSUPPORTED
        if kind != "MISSION_COUNT" and msg.current == 2:
            scale = 1e-7 if kind == "MISSION_ITEM_INT" else 1.0
            point = self._north_east(msg.x * scale, msg.y * scale)
            if isinstance(point, str):
                result = mavlink.MAV_MISSION_INVALID
            elif self._enter(FlightMode.GUIDED, src[0], events, point) == mavlink.MAV_RESULT_ACCEPTED:
                result = mavlink.MAV_MISSION_ACCEPTED
            else:
                result = mavlink.MAV_MISSION_DENIED
        self._send(mavlink.MAVLink_mission_ack_message(*src, result, msg.mission_type))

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
        self._next_due_s = None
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
        self._send(self.reports.build(msg_id, self._last))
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
        name, value = _param_name(msg.param_id), float(msg.param_value)
        why = param_problem(name, value)
        if why is not None:
            if name not in self.params:
                self.refuse("param_set", f"PARAM_SET from {peer!r} refused: {why}")
                return
            self.refuse("param_set", f"PARAM_SET from {peer!r} refused: {why}; kept "
                        f"{self.params[name]:g}")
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
        """Sim time of the next scheduled stream message (inf if every stream is off); asked
        every simulation tick, so it is kept until a poll or an interval change moves it."""
        if self._next_due_s is None:
            due = [self._due_s[i] for i, dt in self.intervals_s.items() if dt > 0.0]
            self._next_due_s = min(due) if due else math.inf
        return self._next_due_s

    def poll(self, telemetry: VehicleTelemetry) -> None:
        """Emit every stream that is due at ``telemetry.time_s``."""
        self._last = telemetry
        t = telemetry.time_s
        self._now_s = t
        self._next_due_s = None
        for msg_id, interval in self.intervals_s.items():
            if interval <= 0.0 or self._due_s[msg_id] > t + 1e-9:
                continue
            self._send(self.reports.build(msg_id, telemetry))
            due = self._due_s[msg_id] + interval
            self._due_s[msg_id] = due if due > t else t + interval

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE) -> None:
        if len(text) > 50:
            raise ParameterError(f"STATUSTEXT is at most 50 characters: {text!r}")
        self._send(mavlink.MAVLink_statustext_message(severity, text.encode(), 0, 0))

    def touchdown(self, telemetry: VehicleTelemetry) -> None:
        """Report ground contact now: STATUSTEXT with the point, then the landed state."""
        self._last = telemetry
        self.statustext(touchdown_text(telemetry.lat_deg, telemetry.lon_deg, telemetry.alt_m))
        self._send(self.reports.build(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, telemetry))
        self._send(self.reports.build(mavlink.MAVLINK_MSG_ID_HEARTBEAT, telemetry))


def _turn(x: float, y: float, yaw_rad: float) -> tuple[float, float]:
    """Body x (forward) / y (right) to north / east for a heading of ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return x * c - y * s, x * s + y * c


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.rstrip("\x00")
