"""Typed MAVLink at the boundary: the wire's integer units in, SI units named in the fields out.

In MAVSDK's style (``lat_deg``, ``relative_alt_m``, ``v_north_m_s``): each type is built from a
pymavlink message and turns back into one, so nothing past this module handles degE7, mm or cm/s.
Type masks are pymavlink's own constants; the lock-step command and the touchdown report, the two
things swarmlink adds on top of MAVLink's common set, have their one home here.
"""

from __future__ import annotations

import functools
import math
import operator
import re
from dataclasses import dataclass

from swarmlink.adapters.mavlink.codec import mavlink
from swarmlink.errors import ProtocolError

M = mavlink

#: Lock-step: COMMAND_LONG with param1 = the sim time (s) to run to, ACKed once the simulation has
#: reached it, so the ACKs are a barrier. The first user command id of MAVLink's common set.
MAV_CMD_SIM_STEP = M.MAV_CMD_USER_1


def _ignore(*fields: str) -> int:
    return functools.reduce(
        operator.or_, (getattr(M, f"POSITION_TARGET_TYPEMASK_{f}_IGNORE") for f in fields)
    )


#: SET_POSITION_TARGET_* type masks; the first two are MAVProxy's ``guided`` and ``velocity`` ones
POSITION_ONLY = _ignore("VX", "VY", "VZ", "AX", "AY", "AZ", "YAW", "YAW_RATE")
VELOCITY_ONLY = _ignore("X", "Y", "Z", "AX", "AY", "AZ", "YAW", "YAW_RATE")
POSITION_AND_VELOCITY = _ignore("AX", "AY", "AZ", "YAW", "YAW_RATE")
XY_POSITION_IGNORED = _ignore("X", "Y")
XY_VELOCITY_IGNORED = _ignore("VX", "VY")
#: SET_ATTITUDE_TARGET: roll and pitch (and yaw) from the quaternion, body rates ignored
ATTITUDE_ONLY = (
    M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
UINT16_UNKNOWN = 0xFFFF  # GLOBAL_POSITION_INT.hdg when the heading is not known


def boot_ms(t_s: float) -> int:
    """``time_boot_ms`` of a sim time: whole milliseconds since boot, wrapping as the field does.

    The 1 µs nudge keeps t = k·10 ms on k·10 ms: ``0.29 * 1000`` is 289.99999999999994 in floats.
    """
    return math.floor(t_s * 1000.0 + 1e-6) & 0xFFFFFFFF


def e7(deg: float) -> int:
    """Degrees as MAVLink's degE7 integer."""
    return round(deg * 1e7)


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


@dataclass(frozen=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT: where a vehicle is, how high and how fast, at its ``time_boot_ms``."""

    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float  # above home
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    heading_deg: float | None = None  # None: not known

    @classmethod
    def from_mavlink(cls, msg: mavlink.MAVLink_global_position_int_message) -> GlobalPosition:
        return cls(
            int(msg.time_boot_ms),
            msg.lat * 1e-7,
            msg.lon * 1e-7,
            msg.alt / 1000.0,
            msg.relative_alt / 1000.0,
            msg.vx / 100.0,
            msg.vy / 100.0,
            msg.vz / 100.0,
            None if msg.hdg == UINT16_UNKNOWN else msg.hdg / 100.0,
        )

    def to_mavlink(self) -> mavlink.MAVLink_global_position_int_message:
        hdg = UINT16_UNKNOWN if self.heading_deg is None else round(self.heading_deg * 100) % 36000
        return mavlink.MAVLink_global_position_int_message(
            self.time_boot_ms,
            e7(self.lat_deg),
            e7(self.lon_deg),
            round(self.alt_amsl_m * 1000.0),
            round(self.relative_alt_m * 1000.0),
            _i16(self.v_north_m_s * 100.0),
            _i16(self.v_east_m_s * 100.0),
            _i16(self.v_down_m_s * 100.0),
            hdg,
        )

    @property
    def in_range(self) -> bool:
        """Latitude and longitude are places on Earth (a forged or garbled report may not be)."""
        return -90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0


@dataclass(frozen=True)
class PositionTarget:
    """SET_POSITION_TARGET_GLOBAL_INT (a setpoint) or POSITION_TARGET_GLOBAL_INT (the commanded
    position reported back); ``type_mask`` says which of position and velocity count."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # in ``frame``: above home for MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    v_north_m_s: float = 0.0
    v_east_m_s: float = 0.0
    v_down_m_s: float = 0.0
    type_mask: int = POSITION_ONLY
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    time_boot_ms: int = 0

    @property
    def uses_position(self) -> bool:
        return not self.type_mask & XY_POSITION_IGNORED

    @property
    def uses_velocity(self) -> bool:
        return not self.type_mask & XY_VELOCITY_IGNORED

    @property
    def finite(self) -> bool:
        values = (self.lat_deg, self.lon_deg, self.alt_m, self.v_north_m_s, self.v_east_m_s)
        return all(math.isfinite(v) for v in values)

    @property
    def in_range(self) -> bool:
        return -90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0

    @classmethod
    def from_mavlink(cls, msg: mavlink.MAVLink_message) -> PositionTarget:
        """From either message (they share their position fields)."""
        return cls(
            msg.lat_int * 1e-7,
            msg.lon_int * 1e-7,
            float(msg.alt),
            float(msg.vx),
            float(msg.vy),
            float(msg.vz),
            int(msg.type_mask),
            int(msg.coordinate_frame),
            int(msg.time_boot_ms),
        )

    def _fields(self) -> tuple:
        return (
            self.frame, self.type_mask, e7(self.lat_deg), e7(self.lon_deg), self.alt_m,
            self.v_north_m_s, self.v_east_m_s, self.v_down_m_s, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def to_setpoint(
        self, target_system: int, target_component: int = 1
    ) -> mavlink.MAVLink_set_position_target_global_int_message:
        return mavlink.MAVLink_set_position_target_global_int_message(
            self.time_boot_ms, target_system, target_component, *self._fields()
        )

    def to_report(self) -> mavlink.MAVLink_position_target_global_int_message:
        return mavlink.MAVLink_position_target_global_int_message(self.time_boot_ms, *self._fields())


def quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float = 0.0) -> list[float]:
    """The unit quaternion [w, x, y, z] of roll, pitch and yaw (aerospace ZYX)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def roll_pitch(q: tuple[float, float, float, float]) -> tuple[float, float]:
    """Roll and pitch (rad) of a unit quaternion [w, x, y, z], aerospace ZYX convention."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


@dataclass(frozen=True)
class AttitudeTarget:
    """SET_ATTITUDE_TARGET: an attitude as a quaternion [w, x, y, z]."""

    q: tuple[float, float, float, float]
    type_mask: int = ATTITUDE_ONLY
    time_boot_ms: int = 0

    @classmethod
    def from_euler(cls, roll_rad: float, pitch_rad: float, time_boot_ms: int = 0) -> AttitudeTarget:
        w, x, y, z = quaternion(roll_rad, pitch_rad)
        return cls((w, x, y, z), ATTITUDE_ONLY, time_boot_ms)

    @classmethod
    def from_mavlink(cls, msg: mavlink.MAVLink_set_attitude_target_message) -> AttitudeTarget:
        w, x, y, z = (float(v) for v in msg.q)
        return cls((w, x, y, z), int(msg.type_mask), int(msg.time_boot_ms))

    def roll_pitch(self) -> tuple[float, float]:
        """Roll and pitch (rad); ProtocolError when the message carries no usable attitude."""
        if self.type_mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            raise ProtocolError("type_mask ignores the attitude (body rates alone are not supported)")
        if not all(math.isfinite(v) for v in self.q):
            raise ProtocolError(f"non-finite quaternion {list(self.q)}")
        norm = math.sqrt(sum(v * v for v in self.q))
        if not 0.9 <= norm <= 1.1:
            raise ProtocolError(f"quaternion norm {norm:.3f} is not 1")
        w, x, y, z = (v / norm for v in self.q)
        return roll_pitch((w, x, y, z))

    def to_mavlink(
        self, target_system: int, target_component: int = 1
    ) -> mavlink.MAVLink_set_attitude_target_message:
        return mavlink.MAVLink_set_attitude_target_message(
            self.time_boot_ms, target_system, target_component, self.type_mask, list(self.q),
            0, 0, 0, 0,
        )  # fmt: skip


def command_long(
    target_system: int, target_component: int, command: int, *params: float
) -> mavlink.MAVLink_command_long_message:
    """COMMAND_LONG with up to seven params (the rest 0), confirmation 0."""
    if len(params) > 7:
        raise ProtocolError(f"COMMAND_LONG {command}: at most 7 params, got {len(params)}")
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    return mavlink.MAVLink_command_long_message(target_system, target_component, command, 0, *p)


def sim_step(t_s: float, target_system: int) -> mavlink.MAVLink_command_long_message:
    """The lock-step command: run the simulation of ``target_system`` to sim time ``t_s``."""
    return command_long(target_system, M.MAV_COMP_ID_AUTOPILOT1, MAV_CMD_SIM_STEP, t_s)


#: STATUSTEXT a vehicle sends at ground contact: where it touched down (degrees, metres AMSL)
TOUCHDOWN = re.compile(r"touchdown (-?\d+\.\d+),(-?\d+\.\d+) ")


def touchdown_text(lat_deg: float, lon_deg: float, alt_amsl_m: float) -> str:
    return f"touchdown {lat_deg:.7f},{lon_deg:.7f} {alt_amsl_m:.1f}m"


def parse_touchdown(text: str) -> tuple[float, float] | None:
    """(lat_deg, lon_deg) of a touchdown STATUSTEXT, or None for any other text."""
    m = TOUCHDOWN.match(text)
    return (float(m[1]), float(m[2])) if m else None
