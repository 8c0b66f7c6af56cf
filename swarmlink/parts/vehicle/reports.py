"""What a vehicle says of itself on MAVLink: its telemetry as HEARTBEAT, GLOBAL_POSITION_INT and
the other streams, built from one :class:`VehicleTelemetry` (sans-I/O; the endpoint schedules them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from swarmlink.adapters.mavlink.codec import mavlink
from swarmlink.adapters.mavlink.messages import GlobalPosition, boot_ms, e7
from swarmlink.errors import ParameterError
from swarmlink.parts.vehicle.autopilot import AircraftState, Mode
from swarmlink.parts.vehicle.modes import Control, FlightMode

DEFAULT_INTERVALS_S: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,  # MAVLink heartbeat rule: 1 Hz
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,  # 10 Hz, ArduPilot SITL's default
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,  # what MAVSDK's gps_info and QGC's GPS widget read
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 1.0,  # airspeed, groundspeed, climb: the HUD, fixedwing_metrics
}
GPS_SATELLITES = 12  # a perfect 3D fix: the count is our choice, HDOP/VDOP 1.0
MIN_INTERVAL_S = 0.01  # fastest stream: one message per FDM tick at 100 Hz
ONE_SHOT_IDS = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

# Sensors we simulate perfectly (SYS_STATUS bitmasks, MAV_SYS_STATUS_SENSOR)
_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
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
    unix_epoch_s: float = 0.0  # SYSTEM_TIME = epoch + sim time
    rx_rejected: int = 0
    control: Control = field(default_factory=Control)  # the flight mode HEARTBEAT reports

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
        # health also says the pre-arm checks pass (ArduPilot's bit): a released glider is armed
        health = _SENSORS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
        return mavlink.MAVLink_sys_status_message(
            _SENSORS, _SENSORS, health, 0, 0xFFFF, -1, -1, 0,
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

    def _gps_raw_int(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        s = tm.state
        cog = round(math.degrees(s.course_rad) * 100.0) % 36000 if s.ground_speed_m_s > 0 else 65535
        return mavlink.MAVLink_gps_raw_int_message(
            int(tm.time_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, e7(tm.lat_deg), e7(tm.lon_deg),
            round(tm.alt_m * 1000.0), 100, 100, round(s.ground_speed_m_s * 100.0), cog,
            GPS_SATELLITES,
        )  # fmt: skip

    def _vfr_hud(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        s = tm.state
        heading = round(math.degrees(s.yaw_rad)) % 360
        return mavlink.MAVLink_vfr_hud_message(
            s.airspeed_m_s, s.ground_speed_m_s, heading, 0, tm.alt_m, -s.v_down_m_s
        )

    def _heartbeat(self, tm: VehicleTelemetry) -> mavlink.MAVLink_message:
        """ArduPlane's HEARTBEAT: its autopilot type, so stations name the modes; CIRCLE and
        MAV_STATE_CRITICAL when swarm control's setpoints stopped (the failsafe)."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        mode = self.control.mode
        status = mavlink.MAV_STATE_ACTIVE
        if tm.landed:
            mode, status = FlightMode.MANUAL, mavlink.MAV_STATE_STANDBY
        else:
            base |= (
                mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            )
            if mode is FlightMode.AUTO and tm.mode is Mode.FAILSAFE:
                mode, status = FlightMode.CIRCLE, mavlink.MAV_STATE_CRITICAL
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(mode),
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
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: Reports._gps_raw_int,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: Reports._vfr_hud,
}
