"""ArduPlane's dialect on the vehicle endpoint: flight modes, who flies the glider, gotos, arming,
the frames about the glider, and the station that takes one glider and gives it back."""

from __future__ import annotations

import math

import pymap3d
import pytest

from swarmlink.adapters.mavlink.messages import POSITION_ONLY, VELOCITY_ONLY
from swarmlink.parts.vehicle.autopilot import Mode, PositionSetpoint, VelocitySetpoint
from swarmlink.parts.vehicle.endpoint import ModeSet, SetpointReceived, VehicleEndpoint
from swarmlink.parts.vehicle.modes import ControlChange, FlightMode
from tests.parts.vehicle.test_vehicle_endpoint import HOME, Gcs, M, acks, telemetry

CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


@pytest.fixture
def ep() -> VehicleEndpoint:
    e = VehicleEndpoint(1, HOME, airspeed_limits_m_s=(6.0, 20.0))
    e.poll(telemetry(0.0))
    e.data_to_send()
    return e


def heartbeat(ep: VehicleEndpoint, gcs: Gcs, t_s: float = 2.0, **kw) -> M.MAVLink_message:
    """The HEARTBEAT of a poll at ``t_s`` (one is due each second of sim time)."""
    gcs.replies()
    ep.poll(telemetry(t_s, **kw))
    return [m for m in gcs.replies() if m.get_type() == "HEARTBEAT"][-1]


def lat_lon(north_m: float, east_m: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, *HOME)
    return lat, lon


@pytest.mark.parametrize("mode", [FlightMode.GUIDED, FlightMode.LOITER, FlightMode.CIRCLE,
                                  FlightMode.RTL, FlightMode.AUTO])
def test_do_set_mode_and_set_mode_set_arduplanes_modes(ep, mode) -> None:
    gcs = Gcs(ep)
    events = gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, CUSTOM,
                                                     int(mode), 0, 0, 0, 0, 0))
    assert acks(gcs.replies()) == [(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)]
    assert events == [ModeSet(mode)]
    assert heartbeat(ep, gcs).custom_mode == mode
    # the SET_MODE message (pymavlink's set_mode on older stations) does the same, ACKed as 11
    events = gcs.send(M.MAVLink_set_mode_message(1, CUSTOM, int(FlightMode.LOITER)))
    assert events == [ModeSet(FlightMode.LOITER)]
    assert acks(gcs.replies()) == [(M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)]


@pytest.mark.parametrize(("base", "custom"), [
    (CUSTOM, 0),  # MANUAL: nobody holds the stick of a released glider
    (CUSTOM, 5),  # FBWA
    (CUSTOM, 13),  # TAKEOFF: a glider cannot
    (CUSTOM, 99),
    (M.MAV_MODE_FLAG_SAFETY_ARMED, 15),  # no custom-mode flag: not ArduPlane's numbering
])
def test_modes_a_glider_cannot_fly_are_denied(ep, base, custom) -> None:
    gcs = Gcs(ep)
    assert gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, custom,
                                                   0, 0, 0, 0, 0)) == []
    assert acks(gcs.replies()) == [(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED)]
    assert ep.control.mode is FlightMode.AUTO and ep.control.changes == []


def test_a_station_takes_one_glider_and_gives_it_back_with_auto(ep) -> None:
    """The onboard controller (same system, component 191) flies it in AUTO; a station (system
    255) sets LOITER: the controller's setpoints are refused until the station sets AUTO."""
    agent, station = Gcs(ep, sysid=1), Gcs(ep, sysid=255)
    agent.enc = type(agent.enc)(1, M.MAV_COMP_ID_ONBOARD_COMPUTER)
    sp = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, 7.0, 0.0, 0, 0, 0, 0, 0, 0)
    assert agent.send(sp, now_s=1.0) == [SetpointReceived(VelocitySetpoint(7.0, 0.0), ("127.0.0.1", 14550))]
    station.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, CUSTOM,
                                                int(FlightMode.LOITER), 0, 0, 0, 0, 0), now_s=3.0)
    assert agent.send(sp, now_s=3.5) == []
    assert ep.rejections()["setpoint_not_in_control"] == 1
    assert heartbeat(ep, station, 4.0).custom_mode == FlightMode.LOITER
    station.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, CUSTOM,
                                                int(FlightMode.AUTO), 0, 0, 0, 0, 0), now_s=9.0)
    assert len(agent.send(sp, now_s=9.5)) == 1
    assert ep.control.changes == [ControlChange(3.0, FlightMode.LOITER, 255),
                                  ControlChange(9.0, FlightMode.AUTO, 255)]
    assert [c.swarm for c in ep.control.changes] == [False, True]


def test_in_guided_the_station_that_set_it_flies_offboard_and_nobody_else(ep) -> None:
    agent, station, other = Gcs(ep, sysid=1), Gcs(ep, sysid=245), Gcs(ep, sysid=200)
    station.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, CUSTOM,
                                                int(FlightMode.GUIDED), 0, 0, 0, 0, 0))
    lat, lon = lat_lon(300.0, 400.0)
    target = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY, round(lat * 1e7),
        round(lon * 1e7), 100.0, 0, 0, 0, 0, 0, 0, 0, 0)
    (ev,) = station.send(target)
    assert isinstance(ev.setpoint, PositionSetpoint)
    assert (ev.setpoint.north_m, ev.setpoint.east_m) == pytest.approx((300.0, 400.0), abs=0.05)
    assert agent.send(target) == [] and other.send(target) == []
    assert ep.rejections()["setpoint_not_in_control"] == 2
    for mode in (FlightMode.LOITER, FlightMode.RTL):  # outside GUIDED, nobody's setpoints
        station.send(M.MAVLink_set_mode_message(1, CUSTOM, int(mode)))
        assert station.send(target) == []


def test_goto_commands_enter_guided_on_their_point(ep) -> None:
    gcs = Gcs(ep)
    lat, lon = lat_lon(-200.0, 500.0)
    # DO_REPOSITION as COMMAND_INT (MAVProxy's guided, MAVSDK's goto_location): x/y in 1e-7°
    (ev,) = gcs.send(M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
        M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, float("nan"), round(lat * 1e7), round(lon * 1e7),
        100.0))
    assert ev.mode is FlightMode.GUIDED and ev.target_ne == pytest.approx((-200.0, 500.0), abs=0.05)
    assert acks(gcs.replies()) == [(M.MAV_CMD_DO_REPOSITION, M.MAV_RESULT_ACCEPTED)]
    # as COMMAND_LONG, degrees in param5/6; one without a point, or off the globe, is denied
    (ev,) = gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_REPOSITION, 0, -1, 1, 0, 0,
                                                    lat, lon, 100.0))
    # a float32 degree resolves ~4e-6° (0.4 m) here: why COMMAND_INT carries 1e-7° integers
    assert ev.mode is FlightMode.GUIDED and ev.target_ne == pytest.approx((-200.0, 500.0), abs=0.5)
    gcs.replies()
    assert acks(gcs.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, float("nan"), float("nan"))) == [
        (M.MAV_CMD_DO_REPOSITION, M.MAV_RESULT_DENIED)]
    assert acks(gcs.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, 95.0, 8.0)) == [
        (M.MAV_CMD_DO_REPOSITION, M.MAV_RESULT_DENIED)]
    # NAV_LAND without a point (MAVSDK's land): circle down where it is and glide onto it
    assert gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0,
                                                   float("nan"), float("nan"), float("nan"),
                                                   0)) == [ModeSet(FlightMode.GUIDED, None)]
    assert gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0,
                                                   0, 0, 0, 0, 0)) == [ModeSet(FlightMode.RTL)]
    assert acks(gcs.replies()) == [(M.MAV_CMD_NAV_LAND, M.MAV_RESULT_ACCEPTED),
                                   (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_RESULT_ACCEPTED)]


def test_a_guided_mission_item_is_a_goto_and_there_are_no_missions(ep) -> None:
    gcs = Gcs(ep)
    lat, lon = lat_lon(100.0, 100.0)
    item = M.MAVLink_mission_item_int_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                              M.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0,
                                              round(lat * 1e7), round(lon * 1e7), 100.0)
    (ev,) = gcs.send(item)
    assert ev.mode is FlightMode.GUIDED and ev.target_ne == pytest.approx((100.0, 100.0), abs=0.05)
    (ack,) = [m for m in gcs.replies() if m.get_type() == "MISSION_ACK"]
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.target_system == 255
    item.current = 0  # an upload's item, not a goto
    assert gcs.send(item) == []
    assert [m.type for m in gcs.replies() if m.get_type() == "MISSION_ACK"] == [
        M.MAV_MISSION_UNSUPPORTED]
    gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert [m.count for m in gcs.replies() if m.get_type() == "MISSION_COUNT"] == [0]


def test_arming_means_flying_until_touchdown(ep) -> None:
    gcs = Gcs(ep)
    arm = M.MAV_CMD_COMPONENT_ARM_DISARM
    assert acks(gcs.command(arm, 1)) == [(arm, M.MAV_RESULT_ACCEPTED)]  # it is: it flies
    assert acks(gcs.command(arm, 0)) == [(arm, M.MAV_RESULT_DENIED)]  # a glider cannot stop
    assert acks(gcs.command(arm, 0, 21196)) == [(arm, M.MAV_RESULT_DENIED)]  # not even forced
    ep.touchdown(telemetry(5.0, landed=True, mode=Mode.LANDED))
    gcs.replies()
    assert acks(gcs.command(arm, 1)) == [(arm, M.MAV_RESULT_DENIED)]  # no second take-off
    assert acks(gcs.command(arm, 0)) == [(arm, M.MAV_RESULT_ACCEPTED)]
    # on the ground no mode can be set, no goto taken
    assert acks(gcs.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, int(FlightMode.LOITER))) == [
        (M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED)]
    assert heartbeat(ep, gcs, 6.0, landed=True, mode=Mode.LANDED).custom_mode == FlightMode.MANUAL


def test_do_change_speed_outside_the_envelope_is_denied(ep) -> None:
    gcs = Gcs(ep)
    for speed, result in ((12.0, M.MAV_RESULT_ACCEPTED), (100.0, M.MAV_RESULT_DENIED),
                          (1.0, M.MAV_RESULT_DENIED), (20.0, M.MAV_RESULT_ACCEPTED)):
        assert acks(gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, speed)) == [
            (M.MAV_CMD_DO_CHANGE_SPEED, result)], speed


@pytest.mark.parametrize(("frame", "turned"), [
    (M.MAV_FRAME_LOCAL_OFFSET_NED, False),
    (M.MAV_FRAME_BODY_NED, True),
    (M.MAV_FRAME_BODY_OFFSET_NED, True),
    (M.MAV_FRAME_BODY_FRD, True),
])
def test_frames_about_the_glider_offset_from_it_and_body_ones_turn_with_its_heading(
        ep, frame, turned) -> None:
    """telemetry(): at north 10, east −5, heading 121.85°. Body x is forward, y right."""
    gcs = Gcs(ep)
    yaw = math.radians(121.85) if turned else 0.0
    (ev,) = gcs.send(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, VELOCITY_ONLY, 0, 0, 0, 5.0, 0.0, 0, 0, 0, 0, 0, 0))
    assert (ev.setpoint.v_north_m_s, ev.setpoint.v_east_m_s) == pytest.approx(
        (5.0 * math.cos(yaw), 5.0 * math.sin(yaw)))
    (ev,) = gcs.send(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, POSITION_ONLY, 100.0, 50.0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    dn = 100.0 * math.cos(yaw) - 50.0 * math.sin(yaw)
    de = 100.0 * math.sin(yaw) + 50.0 * math.cos(yaw)
    assert (ev.setpoint.north_m, ev.setpoint.east_m) == pytest.approx((10.0 + dn, -5.0 + de))
