"""The vehicle's sans-I/O MAVLink face: bytes + sim time in, events and packets out."""

from __future__ import annotations

import itertools
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import (
    ATTITUDE_ONLY,
    MAV_CMD_SIM_STEP,
    POSITION_ONLY,
    VELOCITY_ONLY,
)
from swarmlink.parts.vehicle.autopilot import (
    AircraftState,
    AttitudeSetpoint,
    Mode,
    PositionSetpoint,
    VelocitySetpoint,
)
from swarmlink.parts.vehicle.endpoint import (
    ParamChanged,
    SetpointReceived,
    StepRequested,
    VehicleEndpoint,
    VehicleTelemetry,
)

HOME = (47.0, 8.0, 400.0)  # lat, lon, ground AMSL
GCS = ("127.0.0.1", 14550)
M = mavlink


def telemetry(
    t_s: float = 12.345, landed: bool = False, mode: Mode = Mode.VELOCITY
) -> VehicleTelemetry:
    s = AircraftState(
        north_m=10.0, east_m=-5.0, alt_m=300.0, v_north_m_s=-4.13, v_east_m_s=6.55,
        v_down_m_s=0.12, roll_rad=0.1, pitch_rad=-0.05, yaw_rad=math.radians(121.85),
        roll_rate_rad_s=0.01, pitch_rate_rad_s=0.02, yaw_rate_rad_s=0.03, airspeed_m_s=7.0,
        beta_rad=0.0, qbar_pa=30.0,
    )
    return VehicleTelemetry(t_s, 47.0001234, 8.0005678, 700.0, s, mode, landed)


class Gcs:
    """A ground station talking to one endpoint in memory: pack, feed, decode the answers."""

    def __init__(self, ep: VehicleEndpoint, sysid: int = 255):
        self.ep, self.enc, self.parser = ep, Encoder(sysid, 190), DatagramParser()

    def send(self, msg: M.MAVLink_message, now_s: float = 1.0, peer: object = GCS) -> list:
        return self.ep.receive(self.enc.pack(msg), peer, now_s)

    def replies(self) -> list:
        return [m for pkt in self.ep.data_to_send() for m in self.parser.feed(pkt)]

    def command(self, cmd: int, *params: float, target: int = 1) -> list:
        p = [*params, *[0.0] * (7 - len(params))]
        self.send(M.MAVLink_command_long_message(target, 1, cmd, 0, *p))
        return self.replies()


@pytest.fixture
def ep() -> VehicleEndpoint:
    e = VehicleEndpoint(1, HOME, unix_epoch_s=1_700_000_000.0)
    e.poll(telemetry(0.0))
    e.data_to_send()
    return e


def acks(msgs: list) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"]


def test_streams_follow_sim_time_at_their_default_rates(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    counts: dict[str, int] = {}
    for k in range(1, 1001):  # 10 s of sim time at 100 Hz
        t = k * 0.01
        if t + 1e-9 >= ep.next_due_s():
            ep.poll(telemetry(t))
    for m in gcs.replies():
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["HEARTBEAT"] == 10  # 1 Hz
    assert counts["GLOBAL_POSITION_INT"] == 100  # 10 Hz
    assert counts["ATTITUDE"] == 100
    assert counts["SYS_STATUS"] == counts["EXTENDED_SYS_STATE"] == counts["SYSTEM_TIME"] == 10
    assert counts["HOME_POSITION"] == 2  # every 5 s
    assert counts["GPS_RAW_INT"] == counts["VFR_HUD"] == 10


def test_telemetry_is_in_mavlink_units(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    ep.poll(telemetry(12.345))
    by_type = {m.get_type(): m for m in gcs.replies()}
    gp = by_type["GLOBAL_POSITION_INT"]
    assert gp.time_boot_ms == 12345  # sim time, ms
    assert (gp.lat, gp.lon) == (470001234, 80005678)  # degE7
    assert gp.alt == 700_000 and gp.relative_alt == 300_000  # mm AMSL, mm above home
    assert (gp.vx, gp.vy, gp.vz) == (-413, 655, 12)  # cm/s NED
    assert gp.hdg == 12185  # cdeg
    att = by_type["ATTITUDE"]
    assert att.roll == pytest.approx(0.1) and att.yawspeed == pytest.approx(0.03)
    systime = by_type["SYSTEM_TIME"]
    assert systime.time_unix_usec == round((1_700_000_000.0 + 12.345) * 1e6)
    assert systime.time_boot_ms == 12345
    hb = by_type["HEARTBEAT"]
    assert hb.type == M.MAV_TYPE_FIXED_WING and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 10  # ArduPlane AUTO: swarm control
    assert hb.system_status == M.MAV_STATE_ACTIVE
    assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    gps = by_type["GPS_RAW_INT"]
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible > 4
    assert (gps.lat, gps.lon, gps.alt) == (470001234, 80005678, 700_000)
    assert gps.vel == round(math.hypot(4.13, 6.55) * 100)  # cm/s over ground
    assert gps.cog == pytest.approx(math.degrees(math.atan2(6.55, -4.13)) * 100, abs=1)
    hud = by_type["VFR_HUD"]
    assert hud.airspeed == pytest.approx(7.0) and hud.groundspeed == pytest.approx(7.74, abs=0.01)
    assert hud.heading == 122 and hud.climb == pytest.approx(-0.12) and hud.alt == 700.0
    sys_status = by_type["SYS_STATUS"]  # no battery: MAVLink's "not sent" values
    assert not sys_status.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY
    assert (sys_status.voltage_battery, sys_status.current_battery,
            sys_status.battery_remaining) == (65535, -1, -1)


def test_heartbeat_says_failsafe_and_landed(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    ep.poll(telemetry(1.0, mode=Mode.FAILSAFE))
    hb = next(m for m in gcs.replies() if m.get_type() == "HEARTBEAT")
    assert hb.custom_mode == 1 and hb.system_status == M.MAV_STATE_CRITICAL  # CIRCLE
    ep.touchdown(telemetry(2.0, landed=True, mode=Mode.LANDED))
    msgs = gcs.replies()
    text = next(m for m in msgs if m.get_type() == "STATUSTEXT").text
    assert text == "touchdown 47.0001234,8.0005678 700.0m"
    ess = next(m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE")
    assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_every_command_gets_an_ack(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    gp = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert acks(gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gp, 200_000)) == [
        (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_RESULT_ACCEPTED)]
    assert ep.intervals_s[gp] == pytest.approx(0.2)
    msgs = gcs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, gp)
    assert next(m for m in msgs if m.get_type() == "MESSAGE_INTERVAL").interval_us == 200_000
    assert acks(gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000)) == [
        (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_RESULT_DENIED)]  # not a message we have
    msgs = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home = next(m for m in msgs if m.get_type() == "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (470000000, 80000000, 400_000)
    assert acks(msgs) == [(M.MAV_CMD_REQUEST_MESSAGE, M.MAV_RESULT_ACCEPTED)]
    msgs = gcs.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    cap = next(m for m in msgs if m.get_type() == "AUTOPILOT_VERSION").capabilities
    assert cap & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert acks(gcs.command(M.MAV_CMD_NAV_TAKEOFF)) == [
        (M.MAV_CMD_NAV_TAKEOFF, M.MAV_RESULT_UNSUPPORTED)]
    # DO_CHANGE_SPEED: airspeed 12 m/s accepted, a negative or NaN speed denied
    assert acks(gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, 12.0)) == [
        (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED)]
    assert acks(gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, -5.0)) == [
        (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_DENIED)]
    assert acks(gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, float("nan"))) == [
        (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_DENIED)]
    # COMMAND_INT too, and the ACK is addressed to the sender
    gcs.send(M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0,
                                           0, 0, 0, 0, 0, 0, 0))
    (ack,) = [m for m in gcs.replies() if m.get_type() == "COMMAND_ACK"]
    assert (ack.result, ack.target_system, ack.target_component) == (
        M.MAV_RESULT_UNSUPPORTED, 255, 190)


def test_stream_interval_is_exact_in_sim_time(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 250_000)
    for k in range(1, 501):
        ep.poll(telemetry(k * 0.01))
    stamps = [m.time_boot_ms for m in gcs.replies() if m.get_type() == "GLOBAL_POSITION_INT"]
    gaps = {b - a for a, b in itertools.pairwise(stamps[1:])}  # the first one comes at once
    assert gaps == {250}


def test_commands_for_another_system_are_ignored(ep: VehicleEndpoint) -> None:
    assert Gcs(ep).command(M.MAV_CMD_NAV_TAKEOFF, target=9) == []


def test_sim_step_becomes_an_event_and_waits_for_the_process_to_ack(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    events = gcs.send(M.MAVLink_command_long_message(1, 1, MAV_CMD_SIM_STEP, 0, 2.5,
                                                     0, 0, 0, 0, 0, 0))
    assert events == [StepRequested(2.5, GCS, 255, 190)]
    assert acks(gcs.replies()) == []  # not yet: the ACK is the barrier
    assert acks(gcs.command(MAV_CMD_SIM_STEP, float("nan"))) == [
        (MAV_CMD_SIM_STEP, M.MAV_RESULT_DENIED)]


def local_ned(
    mask: int, x: float = 0.0, y: float = 0.0, vx: float = 0.0, vy: float = 0.0,
    frame: int = M.MAV_FRAME_LOCAL_NED,
) -> M.MAVLink_message:
    return M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, x, y, -100.0, vx, vy, 0.0, 0, 0, 0, 0, 0)


def global_int(mask: int, lat: int, lon: int, vx: float = 0.0, vy: float = 0.0,
               frame: int = M.MAV_FRAME_GLOBAL_INT) -> M.MAVLink_message:
    return M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, mask, lat, lon, 100.0, vx, vy, 0, 0, 0, 0, 0, 0)


def attitude_q(roll_deg: float, pitch_deg: float, yaw_rad: float) -> list[float]:
    cr, sr = math.cos(math.radians(roll_deg / 2)), math.sin(math.radians(roll_deg / 2))
    cp, sp = math.cos(math.radians(pitch_deg / 2)), math.sin(math.radians(pitch_deg / 2))
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def test_setpoints_honour_type_mask(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    (ev,) = gcs.send(local_ned(VELOCITY_ONLY, x=999.0, vx=3.0, vy=4.0))
    assert ev == SetpointReceived(VelocitySetpoint(3.0, 4.0), GCS)
    (ev,) = gcs.send(local_ned(POSITION_ONLY, x=120.0, y=-30.0, vx=99.0))
    assert ev.setpoint == PositionSetpoint(120.0, -30.0)
    # global: 0.001° north of home is ~111 m north
    (ev,) = gcs.send(global_int(POSITION_ONLY, 470010000, 80000000,
                                frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
    assert ev.setpoint.north_m == pytest.approx(111.2, abs=0.5)
    assert ev.setpoint.east_m == pytest.approx(0.0, abs=0.01)
    (ev,) = gcs.send(global_int(VELOCITY_ONLY, 0, 0, vx=-2.0, vy=6.0))
    assert ev.setpoint == VelocitySetpoint(-2.0, 6.0)
    # attitude: 30° right bank, 5° nose down, any yaw
    q = attitude_q(30.0, -5.0, 0.7)
    (ev,) = gcs.send(M.MAVLink_set_attitude_target_message(0, 1, 1, ATTITUDE_ONLY, q, 0, 0, 0, 0))
    assert isinstance(ev.setpoint, AttitudeSetpoint)
    assert math.degrees(ev.setpoint.roll_rad) == pytest.approx(30.0)
    assert math.degrees(ev.setpoint.pitch_rad) == pytest.approx(-5.0)


BAD_SETPOINTS = [
    pytest.param(local_ned(VELOCITY_ONLY, vx=float("nan"), vy=1.0), id="nan-velocity"),
    pytest.param(local_ned(VELOCITY_ONLY, vx=500.0), id="velocity-out-of-range"),
    pytest.param(local_ned(VELOCITY_ONLY, vx=0.0, vy=0.0), id="zero-velocity-no-course"),
    pytest.param(local_ned(POSITION_ONLY, x=float("inf")), id="infinite-position"),
    pytest.param(local_ned(POSITION_ONLY, x=5e6), id="position-out-of-range"),
    pytest.param(local_ned(0x0FFF), id="mask-ignores-everything"),
    pytest.param(local_ned(VELOCITY_ONLY, vx=3.0, frame=M.MAV_FRAME_GLOBAL), id="unsupported-frame"),
    pytest.param(global_int(POSITION_ONLY, 950000000, 0), id="latitude-95-deg"),
    pytest.param(M.MAVLink_set_attitude_target_message(
        0, 1, 1, 0, [float("nan"), 0, 0, 0], 0, 0, 0, 0), id="nan-quaternion"),
    pytest.param(M.MAVLink_set_attitude_target_message(
        0, 1, 1, 0, [3.0, 0, 0, 0], 0, 0, 0, 0), id="quaternion-not-unit"),
    pytest.param(M.MAVLink_set_attitude_target_message(
        0, 1, 1, M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE, [1, 0, 0, 0], 0, 0, 0, 0),
        id="attitude-ignored"),
]


@pytest.mark.parametrize("bad", BAD_SETPOINTS)
def test_bad_setpoints_are_rejected_logged_and_counted(
    ep: VehicleEndpoint, bad: M.MAVLink_message, caplog: pytest.LogCaptureFixture,
) -> None:
    gcs = Gcs(ep)
    assert gcs.send(local_ned(VELOCITY_ONLY, vx=5.0)) != []  # a good one first
    assert gcs.send(bad) == []  # no event: the autopilot keeps the good one
    assert ep.setpoints_rejected == 1
    assert "rejected SET_" in caplog.text and "last good setpoint kept" in caplog.text


def test_parameter_protocol(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    gcs.send(M.MAVLink_param_request_list_message(1, 1))
    values = {m.param_id: m.param_value for m in gcs.replies() if m.get_type() == "PARAM_VALUE"}
    assert values == {"SP_TIMEOUT_S": 1.0, "ORBIT_RADIUS_M": 30.0, "BANK_MAX_DEG": 45.0,
                      "FINAL_GLIDE": 1.0}
    events = gcs.send(M.MAVLink_param_set_message(1, 1, b"ORBIT_RADIUS_M", 55.0,
                                                  M.MAV_PARAM_TYPE_REAL32))
    assert events == [ParamChanged("ORBIT_RADIUS_M", 55.0)]
    (pv,) = gcs.replies()
    assert (pv.param_id, pv.param_value, pv.param_count) == ("ORBIT_RADIUS_M", 55.0, 4)
    # out of range: refused, the reply carries the value still in force
    assert gcs.send(M.MAVLink_param_set_message(1, 1, b"BANK_MAX_DEG", 89.0, 9)) == []
    (pv,) = gcs.replies()
    assert pv.param_value == 45.0
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert gcs.replies()[0].param_id == "SP_TIMEOUT_S"
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"BANK_MAX_DEG", -1))
    assert gcs.replies()[0].param_index == 2


def test_timesync_is_answered_with_sim_time(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    gcs.send(M.MAVLink_timesync_message(0, 424242), now_s=3.5)
    (ts,) = gcs.replies()
    assert (ts.tc1, ts.ts1) == (3_500_000_000, 424242)


def test_peers_are_those_that_sent_valid_mavlink(ep: VehicleEndpoint) -> None:
    gcs = Gcs(ep)
    ep.receive(b"\x00garbage", ("127.0.0.1", 1), 0.0)
    gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), peer=("127.0.0.1", 2))
    assert ep.peers == [("127.0.0.1", 2)]
    assert ep.rx_rejected >= 1


@settings(max_examples=200)
@given(st.lists(st.binary(max_size=300), max_size=8))
def test_random_datagrams_never_raise(datagrams: list[bytes]) -> None:
    ep = VehicleEndpoint(1, HOME)
    for d in datagrams:
        ep.receive(d, GCS, 0.0)  # must not raise
    assert ep.handler_errors == 0


def test_bad_crc_truncated_and_random_datagrams_all_count_as_rejected(ep: VehicleEndpoint) -> None:
    rng = random.Random(7)
    good = Encoder(255, 190).pack(local_ned(VELOCITY_ONLY, vx=5.0))
    n = 300
    for _ in range(n):
        ep.receive(good[:-1] + bytes([good[-1] ^ 0xFF]), GCS, 0.0)  # bad CRC
        ep.receive(good[: rng.randrange(1, len(good) - 1)], GCS, 0.0)  # truncated
    assert ep.rx_rejected == 2 * n
    for _ in range(n):
        ep.receive(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64))), GCS, 0.0)
    assert ep.rx_rejected > 2 * n + n // 2
    assert ep.receive(good, GCS, 0.0) != []  # still decodes good input afterwards
