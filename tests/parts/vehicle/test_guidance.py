"""Guidance on the real JSBSim glider, lock-stepped faster than real time, setpoints over MAVLink
bytes into the vehicle endpoint (no sockets: the in-process path of ``fast`` mode)."""

from __future__ import annotations

import math

import pymap3d
import pytest

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import (
    ATTITUDE_ONLY,
    POSITION_ONLY,
    VELOCITY_ONLY,
)
from swarmlink.parts.clock import StepClock
from swarmlink.parts.vehicle.airframe import MINISGS_ENVELOPE, InitialState
from swarmlink.parts.vehicle.autopilot import Mode, VelocitySetpoint, wrap_pi
from swarmlink.parts.vehicle.node import SitlNode, make_node

M = mavlink
GCS = ("agent", 1)
START = InitialState(47.0, 8.0, 900.0, heading_deg=0.0, airspeed_m_s=7.0, terrain_alt_m=400.0)


class Flight:
    """One glider, its lock-step clock and an agent that streams setpoints at 5 Hz of sim time."""

    def __init__(self, init: InitialState = START):
        self.clock = StepClock()
        self.node: SitlNode = make_node(init, self.clock)
        self.enc = Encoder(200, 1)
        self.parser = DatagramParser()
        self.samples: list = []  # (t_s, AircraftState) every 0.1 s
        self.received: list = []
        self.last_sent_s = -math.inf

    def send(self, msg: M.MAVLink_message) -> None:
        self.node.receive(self.enc.pack(msg), GCS)
        self.last_sent_s = self.node.time_s

    def fly(self, duration_s: float, setpoint: M.MAVLink_message | None = None) -> None:
        end = self.node.time_s + duration_s
        k = 0
        while self.node.time_s < end - 1e-9:
            if setpoint is not None and k % 2 == 0:
                self.send(setpoint)
            self.clock.advance(0.1)
            self.node.advance()
            k += 1
            self.samples.append((self.node.time_s, self.node.glider.aircraft_state()))
            for pkt in self.node.data_to_send():
                self.received.extend(self.parser.feed(pkt))

    def since(self, t_s: float) -> list:
        return [s for t, s in self.samples if t >= t_s - 1e-9]


def velocity(vn: float, ve: float) -> M.MAVLink_message:
    return M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0)


def attitude(roll_deg: float, pitch_deg: float) -> M.MAVLink_message:
    r, p = math.radians(roll_deg) / 2, math.radians(pitch_deg) / 2
    q = [math.cos(r) * math.cos(p), math.sin(r) * math.cos(p),
         math.cos(r) * math.sin(p), -math.sin(r) * math.sin(p)]
    return M.MAVLink_set_attitude_target_message(0, 1, 1, ATTITUDE_ONLY, q, 0, 0, 0, 0)


def position_global(north_m: float, east_m: float) -> M.MAVLink_message:
    lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, START.lat_deg, START.lon_deg,
                                       START.terrain_alt_m)
    return M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY, round(lat * 1e7),
        round(lon * 1e7), 100.0, 0, 0, 0, 0, 0, 0, 0, 0)


def assert_inside_envelope(states: list) -> None:
    """Airspeed between stall and V_max, and no energy from nowhere: a glider in still air
    descends on average (specific energy h + V²/2g falls over every 10 s window)."""
    env = MINISGS_ENVELOPE
    for s in states:
        assert env.airspeed_stall_m_s < s.airspeed_m_s < env.airspeed_max_m_s, s
    energy = [s.alt_m + s.airspeed_m_s**2 / (2 * 9.80665) for s in states]
    for a, b in zip(energy, energy[100:], strict=False):  # samples are 0.1 s apart
        assert b < a


def test_velocity_setpoint_turns_90_degrees_within_10_deg_in_15_s() -> None:
    f = Flight()
    f.fly(15.0, velocity(7.0, 0.0))  # settle flying north
    t_cmd = f.node.time_s
    f.fly(25.0, velocity(0.0, 7.0))  # then east
    errs = [(t - t_cmd, abs(math.degrees(wrap_pi(s.course_rad - math.pi / 2))))
            for t, s in f.samples if t > t_cmd]
    settled_after = max((dt for dt, e in errs if e > 10.0), default=0.0)
    # within 10° from then on, and that moment is no later than 15 s after the command
    assert settled_after <= 15.0, f"course error above 10° until {settled_after:.1f} s"
    assert errs[-1][1] < 3.0
    assert f.node.glider.autopilot.mode(f.node.time_s) is Mode.VELOCITY
    steady = f.since(t_cmd + 15.0)
    # airspeed tracks the commanded 7 m/s ground speed (still air) within 5%
    assert sum(s.airspeed_m_s for s in steady) / len(steady) == pytest.approx(7.0, rel=0.05)
    assert_inside_envelope(f.since(5.0))


def test_attitude_setpoint_holds_bank_within_3_deg() -> None:
    f = Flight()
    f.fly(10.0, velocity(7.0, 0.0))
    t_cmd = f.node.time_s
    f.fly(35.0, attitude(30.0, -4.0))
    hold = f.since(t_cmd + 10.0)  # after the roll-in
    worst = max(abs(math.degrees(s.roll_rad) - 30.0) for s in hold)
    assert worst <= 3.0, f"bank strayed {worst:.2f}° from 30°"
    assert f.node.glider.autopilot.mode(f.node.time_s) is Mode.ATTITUDE
    assert_inside_envelope(f.since(5.0))


def test_position_setpoint_orbits_the_point_at_the_commanded_radius() -> None:
    f = Flight()
    f.send(M.MAVLink_param_set_message(1, 1, b"ORBIT_RADIUS_M", 40.0, M.MAV_PARAM_TYPE_REAL32))
    f.fly(150.0, position_global(0.0, 150.0))
    orbit = f.since(90.0)
    radii = [math.hypot(s.north_m, s.east_m - 150.0) for s in orbit]
    assert min(radii) >= 0.8 * 40.0 and max(radii) <= 1.2 * 40.0, (min(radii), max(radii))
    # and it really goes round: the bearing from the centre sweeps the full circle
    bearings = {int(math.degrees(math.atan2(s.east_m - 150.0, s.north_m)) // 30) for s in orbit}
    assert len(bearings) == 12
    assert_inside_envelope(f.since(5.0))


def test_do_change_speed_sets_the_airspeed_of_position_guidance() -> None:
    f = Flight()
    f.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 12.0, 0, 0, 0, 0, 0))
    f.send(M.MAVLink_param_set_message(1, 1, b"ORBIT_RADIUS_M", 60.0, M.MAV_PARAM_TYPE_REAL32))
    f.fly(120.0, position_global(0.0, 150.0))
    speeds = [s.airspeed_m_s for s in f.since(60.0)]
    assert abs(sum(speeds) / len(speeds) - 12.0) < 1.0  # within 1 m/s of the commanded airspeed
    assert_inside_envelope(f.since(5.0))


@pytest.mark.parametrize(
    ("alt_m", "north_m", "east_m", "heading_deg"),
    [(20.0, 40.0, 0.0, 90.0), (15.0, -60.0, 30.0, 0.0), (30.0, 100.0, 100.0, 180.0),
     (12.0, 0.0, -30.0, 45.0), (25.0, 20.0, 20.0, 270.0), (40.0, 0.0, 0.0, 300.0)],
)
def test_position_setpoint_lands_on_the_point(
    alt_m: float, north_m: float, east_m: float, heading_deg: float
) -> None:
    """The final glide: from any side, height and heading the glider touches down on the point,
    not wherever it happens to be on its orbit. Within 8 m (measured 1.1–3.1 m over these and two
    more geometries; circling the point instead landed 14–51 m off, the orbit's 30 m radius and
    the way in)."""
    f = Flight(InitialState(47.0, 8.0, 400.0 + alt_m, heading_deg=heading_deg,
                            airspeed_m_s=12.0, terrain_alt_m=400.0))
    f.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 12.0, 0, 0, 0, 0, 0))
    target = position_global(north_m, east_m)
    while not f.node.glider.landed and f.node.time_s < 120.0:
        f.fly(1.0, target)
    g = f.node.glider
    assert g.landed and g.autopilot.on_final
    e, n, _ = g.home_frame.to_local(*g.touchdown)
    assert math.hypot(n - north_m, e - east_m) <= 8.0, (n, e)


def test_final_glide_0_circles_the_point_down_to_the_ground() -> None:
    """FINAL_GLIDE = 0, as an autopilot without our final glide: it lands on its orbit."""
    f = Flight(InitialState(47.0, 8.0, 430.0, heading_deg=90.0, airspeed_m_s=12.0,
                            terrain_alt_m=400.0))
    f.send(M.MAVLink_param_set_message(1, 1, b"FINAL_GLIDE", 0.0, M.MAV_PARAM_TYPE_REAL32))
    target = position_global(40.0, 0.0)
    while not f.node.glider.landed and f.node.time_s < 300.0:
        f.fly(1.0, target)
    g = f.node.glider
    assert g.landed and not g.autopilot.on_final
    e, n, _ = g.home_frame.to_local(*g.touchdown)
    assert math.hypot(n - 40.0, e) > 10.0, (n, e)  # the final glide lands within 8 m


def test_no_setpoint_for_more_than_1_s_flies_the_failsafe_orbit() -> None:
    f = Flight()
    f.fly(5.0, velocity(7.0, 0.0))
    t_last = f.last_sent_s
    ap = f.node.glider.autopilot
    f.fly(1.5)
    assert ap.mode(t_last + 1.0) is Mode.VELOCITY
    assert ap.mode(t_last + 1.01) is Mode.FAILSAFE
    f.fly(100.0)
    hb = [m for m in f.received if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 1 and hb.system_status == M.MAV_STATE_CRITICAL
    # it circles the point where the failsafe began, at the default 30 m
    t_fs = t_last + 1.0
    centre = min(f.samples, key=lambda ts: abs(ts[0] - t_fs))[1]
    radii = [math.hypot(s.north_m - centre.north_m, s.east_m - centre.east_m)
             for s in f.since(t_fs + 60.0)]
    assert 0.8 * 30.0 <= min(radii) and max(radii) <= 1.2 * 30.0
    assert_inside_envelope(f.since(5.0))


def test_touchdown_is_reported_integration_stops_and_the_vehicle_keeps_answering() -> None:
    f = Flight(InitialState(47.0, 8.0, 415.0, terrain_alt_m=400.0))  # 15 m above the terrain
    f.fly(150.0)
    g = f.node.glider
    assert g.landed
    texts = [m.text for m in f.received if m.get_type() == "STATUSTEXT"]
    assert len(texts) == 1 and texts[0].startswith("touchdown ")
    _, lat_lon, alt_m = texts[0].split()
    lat, lon = (float(v) for v in lat_lon.split(","))
    alt = float(alt_m.removesuffix("m"))
    assert (lat, lon) == pytest.approx(g.touchdown[:2], abs=1e-7)
    assert alt == pytest.approx(400.0, abs=0.5)  # on the terrain
    ess = [m for m in f.received if m.get_type() == "EXTENDED_SYS_STATE"][-1]
    assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    steps, t = g.fdm_steps, f.node.time_s
    f.fly(5.0)
    assert g.fdm_steps == steps and f.node.time_s == pytest.approx(t + 5.0)
    f.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                          M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    f.fly(0.1)
    assert any(m.get_type() == "COMMAND_ACK" and m.result == M.MAV_RESULT_ACCEPTED
               for m in f.received[-20:])
    gp = [m for m in f.received if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    assert abs(gp.relative_alt) < 500  # mm: on the ground
    # landed means still: JSBSim stopped with the touchdown's velocity, the reports say zero
    assert (gp.vx, gp.vy, gp.vz) == (0, 0, 0)
    s = g.aircraft_state()
    assert s.ground_speed_m_s == s.v_down_m_s == s.airspeed_m_s == s.yaw_rate_rad_s == 0.0
    assert gp.time_boot_ms == pytest.approx(f.node.time_s * 1000, abs=100)


def test_another_jsbsim_model_loads_with_an_estimated_envelope_and_glides() -> None:
    """``--aircraft`` takes any JSBSim model: the full-size ``SGS`` sailplane gets an envelope
    estimated from its weight and wing area, and holds a straight glide at that cruise speed.
    (Turns on it overshoot: the inner-loop gains are tuned for minisgs, see the README.)"""
    clock = StepClock()
    node = make_node(InitialState(47.0, 8.0, 1400.0, airspeed_m_s=25.0, terrain_alt_m=400.0),
                     clock, aircraft="SGS")
    env = node.glider.autopilot.envelope
    assert env != MINISGS_ENVELOPE and 10.0 < env.airspeed_stall_m_s < 25.0
    states = []
    while node.time_s < 40.0:
        node.glider.autopilot.command(VelocitySetpoint(env.airspeed_cruise_m_s, 0.0), node.time_s)
        clock.advance(0.1)
        node.advance()
        if node.time_s > 20.0:
            states.append(node.glider.aircraft_state())
    assert not node.glider.landed
    assert all(env.airspeed_stall_m_s < s.airspeed_m_s < env.airspeed_max_m_s for s in states)
    mean_v = sum(s.airspeed_m_s for s in states) / len(states)
    assert mean_v == pytest.approx(env.airspeed_cruise_m_s, rel=0.15)


def test_a_station_goto_is_held_without_setpoints_and_rtl_circles_home() -> None:
    """DO_REPOSITION 500 m east (COMMAND_INT, as MAVProxy's guided sends it): with no setpoint
    after it the glider does not fall into the failsafe but circles the point; RTL then takes it
    back over home. Without a target it would circle where the failsafe began."""
    f = Flight()
    lat, lon, _ = pymap3d.ned2geodetic(0.0, 500.0, 0.0, START.lat_deg, START.lon_deg,
                                       START.terrain_alt_m)
    f.send(M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
        M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0, round(lat * 1e7), round(lon * 1e7), 100.0))
    f.fly(150.0)
    ap = f.node.glider.autopilot
    assert ap.mode(f.node.time_s) is Mode.POSITION  # held: no timeout into the failsafe
    late = f.since(f.node.time_s - 30.0)
    assert max(math.hypot(s.north_m, s.east_m - 500.0) for s in late) < 80.0
    hb = [m for m in f.received if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 15  # GUIDED
    f.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0,
                                          0, 0, 0, 0, 0, 0, 0))
    f.fly(150.0)
    late = f.since(f.node.time_s - 30.0)
    assert max(math.hypot(s.north_m, s.east_m) for s in late) < 80.0
    assert [m for m in f.received if m.get_type() == "HEARTBEAT"][-1].custom_mode == 11  # RTL
