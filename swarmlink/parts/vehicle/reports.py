"""What a vehicle says of itself on MAVLink: its telemetry as HEARTBEAT, GLOBAL_POSITION_INT and
the other streams, built from one :class:`VehicleTelemetry` (sans-I/O; the endpoint schedules them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmlink.adapters.mavlink.codec import mavlink
from swarmlink.adapters.mavlink.messages import GlobalPosition, boot_ms, e7
from swarmlink.errors import ParameterError
from swarmlink.parts.vehicle.autopilot import AircraftState, Mode

DEFAULT_INTERVALS_S: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,  # MAVLink heartbeat rule: 1 Hz
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,  # 10 Hz, ArduPilot SITL's default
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
class VehicleTelemetry:
    """One instant of the flight, as the MAVLink face reports it."""

    time_s: float  # simulation time since boot
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level
    state: AircraftState  # local NED about home, attitude, rates, airspeed
    mode: Mode
    landed: bool


@dataclass
class Reports:
    """Builds the vehicle's messages; ``rx_rejected`` is what SYS_STATUS reports as comm errors."""

    system_id: int
    home: tuple[float, float, float]  # lat_deg, lon_deg, alt_m AMSL
    unix_epoch_s: float = 0.0  # SYSTEM_TIME = epoch + sim time (0 keeps fast mode pure)
    rx_rejected: int = 0

    def build(self, msg_id: int, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        builder = _BUILDERS.get(msg_id)
        if builder is None:
            raise ParameterError(f"no builder for message id {msg_id}")
        return builder(self, tm)

    def _global_position(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        s = tm.state
        return GlobalPosition(
            boot_ms(tm.time_s), tm.lat_deg, tm.lon_deg, tm.alt_m, tm.alt_m - self.home[2],
            s.v_north_m_s, s.v_east_m_s, s.v_down_m_s, math.degrees(s.yaw_rad),
        ).to_mavlink()  # fmt: skip

    def _attitude_report(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        s = tm.state
        return mavlink.MAVLink_attitude_message(
            boot_ms(tm.time_s), s.roll_rad, s.pitch_rad, s.yaw_rad,
            s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s,
        )  # fmt: skip

    def _sys_status(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_sys_status_message(
            _SENSORS, _SENSORS, _SENSORS, 0, 0xFFFF, -1, -1, 0,
            min(self.rx_rejected, 0xFFFF), 0, 0, 0, 0,
        )  # fmt: skip

    def _extended_sys_state(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        landed = mavlink.MAV_LANDED_STATE_ON_GROUND if tm.landed else mavlink.MAV_LANDED_STATE_IN_AIR
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)

    def _system_time(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_system_time_message(
            round((self.unix_epoch_s + tm.time_s) * 1e6), boot_ms(tm.time_s)
        )

    def _home_position(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        lat, lon, alt = self.home
        return mavlink.MAVLink_home_position_message(
            e7(lat), e7(lon), round(alt * 1000.0),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(tm.time_s * 1e6),
        )  # fmt: skip

    def _autopilot_version(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_autopilot_version_message(
            _CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.system_id
        )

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


_BUILDERS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: Reports._heartbeat,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: Reports._global_position,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: Reports._attitude_report,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: Reports._sys_status,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: Reports._extended_sys_state,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: Reports._system_time,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: Reports._home_position,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: Reports._autopilot_version,
}
