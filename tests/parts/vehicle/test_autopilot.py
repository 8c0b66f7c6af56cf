"""Pure tests of the glider's guidance and inner loops (no JSBSim, no sockets)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmlink.errors import ParameterError
from swarmlink.parts.vehicle.autopilot import (
    G_M_S2,
    AircraftState,
    AttitudeSetpoint,
    Autopilot,
    Envelope,
    Mode,
    PositionSetpoint,
    VelocitySetpoint,
    bank_for_course,
    check_setpoint,
    orbit_course_rad,
    orbit_turn_rate_ff,
    wrap_pi,
)

ENV = Envelope(airspeed_stall_m_s=4.0, airspeed_min_m_s=5.2, airspeed_cruise_m_s=7.0,
               airspeed_max_m_s=15.0)


def level_state(**kw: float) -> AircraftState:
    """Wings-level flight north at 7 m/s, 100 m above home, overridable field by field."""
    base = dict(
        north_m=0.0, east_m=0.0, alt_m=100.0, v_north_m_s=7.0, v_east_m_s=0.0, v_down_m_s=0.2,
        roll_rad=0.0, pitch_rad=math.radians(-3.0), yaw_rad=0.0, roll_rate_rad_s=0.0,
        pitch_rate_rad_s=0.0, yaw_rate_rad_s=0.0, airspeed_m_s=7.0, beta_rad=0.0, qbar_pa=30.0,
    )
    base.update(kw)
    return AircraftState(**base)


@given(st.floats(-100.0, 100.0))
def test_wrap_pi_stays_in_range_and_keeps_the_angle(a: float) -> None:
    w = wrap_pi(a)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


def test_min_turn_radius_is_the_coordinated_turn_formula() -> None:
    # R = V²/(g tan φ): at 7 m/s and 45°, 49/9.80665 = 4.997 m
    assert ENV.min_turn_radius_m(7.0) == pytest.approx(49.0 / G_M_S2)


@pytest.mark.parametrize(
    "speeds",
    [
        (5.0, 4.0, 7.0, 15.0),  # min below stall
        (4.0, 5.2, 16.0, 15.0),  # cruise above max
        (0.0, 5.2, 7.0, 15.0),  # zero stall speed
        (4.0, float("nan"), 7.0, 15.0),  # NaN
    ],
)
def test_envelope_rejects_disordered_speeds(speeds: tuple[float, ...]) -> None:
    with pytest.raises(ParameterError):
        Envelope(*speeds)


def test_orbit_field_points_at_the_centre_from_far_and_along_the_circle_on_it() -> None:
    # far north of the centre: fly south (course ±π) whichever the direction
    far = orbit_course_rad(10_000.0, 0.0, 0.0, 0.0, 30.0, True, 2.0, 30.0)
    assert abs(wrap_pi(far - math.pi)) < math.radians(1.0)
    # on the circle, north of the centre, clockwise: fly east (+π/2); counter-clockwise: west
    on = (30.0, 0.0, 0.0, 0.0, 30.0)
    assert orbit_course_rad(*on, True, 2.0, 30.0) == pytest.approx(math.pi / 2)
    assert orbit_course_rad(*on, False, 2.0, 30.0) == pytest.approx(-math.pi / 2)
    # 10 m outside a 5 m circle: the slope uses max(R, L) = 30 m, so the course is
    # tangent + atan(2·10/30), not tangent + atan(2·10/5)
    out = orbit_course_rad(15.0, 0.0, 0.0, 0.0, 5.0, True, 2.0, 30.0)
    assert out == pytest.approx(math.pi / 2 + math.atan(20.0 / 30.0))


def test_orbit_feed_forward_is_v_over_r_on_the_circle_and_fades_away() -> None:
    assert orbit_turn_rate_ff(30.0, 30.0, 7.0, True, 30.0) == pytest.approx(7.0 / 30.0)
    assert orbit_turn_rate_ff(30.0, 30.0, 7.0, False, 30.0) == pytest.approx(-7.0 / 30.0)
    assert orbit_turn_rate_ff(45.0, 30.0, 7.0, True, 30.0) == pytest.approx(0.5 * 7.0 / 30.0)
    assert orbit_turn_rate_ff(75.0, 30.0, 7.0, True, 30.0) == 0.0


def test_bank_for_course_turns_toward_the_error_and_saturates() -> None:
    assert bank_for_course(0.2, 7.0, 0.5, ENV.bank_max_rad) > 0.0
    assert bank_for_course(-0.2, 7.0, 0.5, ENV.bank_max_rad) < 0.0
    assert bank_for_course(math.pi, 7.0, 5.0, ENV.bank_max_rad) == ENV.bank_max_rad
    # unsaturated: φ = atan(V k Δχ / g)
    assert bank_for_course(0.1, 7.0, 0.5, ENV.bank_max_rad) == pytest.approx(
        math.atan(7.0 * 0.05 / G_M_S2))


@pytest.mark.parametrize(
    "sp",
    [
        VelocitySetpoint(float("nan"), 1.0),  # NaN field
        VelocitySetpoint(200.0, 0.0),  # faster than any glider
        VelocitySetpoint(0.0, 0.0),  # no course: a glider cannot hover
        AttitudeSetpoint(math.radians(120.0), 0.0),  # beyond ±90°
        AttitudeSetpoint(0.0, float("inf")),  # infinite pitch
        PositionSetpoint(2.0e6, 0.0),  # 2000 km from home
        PositionSetpoint(0.0, 0.0, radius_m=-5.0),  # negative radius
    ],
)
def test_check_setpoint_names_every_unusable_setpoint(sp: object) -> None:
    assert isinstance(check_setpoint(sp), str)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        Autopilot(ENV).command(sp, 0.0)  # type: ignore[arg-type]


def test_mode_follows_setpoints_and_falls_back_to_failsafe_after_the_timeout() -> None:
    ap = Autopilot(ENV, setpoint_timeout_s=1.0)
    assert ap.mode(0.0) is Mode.FAILSAFE  # nothing commanded yet
    ap.command(VelocitySetpoint(5.0, 5.0), now_s=10.0)
    assert ap.mode(10.5) is Mode.VELOCITY
    assert ap.mode(11.0) is Mode.VELOCITY  # exactly 1 s: still in force
    assert ap.mode(11.01) is Mode.FAILSAFE  # more than 1 s of sim time
    ap.command(AttitudeSetpoint(0.1, 0.0), now_s=12.0)
    assert ap.mode(12.0) is Mode.ATTITUDE
    ap.command(PositionSetpoint(10.0, 10.0), now_s=13.0)
    assert ap.mode(13.0) is Mode.POSITION
    ap.set_landed()
    assert ap.mode(13.0) is Mode.LANDED
    assert ap.update(level_state(), 13.0, 0.02).aileron == 0.0


def test_failsafe_orbits_the_point_where_it_began() -> None:
    ap = Autopilot(ENV, setpoint_timeout_s=1.0, orbit_radius_m=30.0)
    ap.command(VelocitySetpoint(7.0, 0.0), now_s=0.0)
    ap.update(level_state(north_m=500.0, east_m=0.0), 0.5, 0.02)
    ap.update(level_state(north_m=520.0, east_m=0.0), 2.0, 0.02)  # failsafe starts here
    # moments later, 30 m north of that point heading north: the clockwise orbit wants east, a
    # right turn, so the commanded bank is positive
    ap.update(level_state(north_m=550.0, east_m=0.0), 2.5, 0.02)
    assert ap.mode(2.5) is Mode.FAILSAFE
    assert ap.bank_cmd_rad > 0.0


def test_orbit_radius_is_never_below_the_envelope_minimum() -> None:
    ap = Autopilot(ENV)
    # no measured minimum in ENV: 4 × the cruise turn radius at the bank limit
    assert ENV.orbit_min_m() == pytest.approx(4.0 * ENV.min_turn_radius_m(7.0))
    assert ap.orbit_radius_for(1.0) == pytest.approx(ENV.orbit_min_m())
    assert ap.orbit_radius_for(None) == 30.0
    assert ap.orbit_radius_for(80.0) == 80.0
    measured = Autopilot(Envelope(4.0, 5.2, 7.0, 15.0, orbit_radius_min_m=20.0))
    assert measured.orbit_radius_for(5.0) == 20.0


def test_final_glide_begins_once_the_line_to_the_point_is_no_steeper_than_the_glide() -> None:
    ap = Autopilot(ENV)
    point = PositionSetpoint(100.0, 0.0)  # 100 m ahead of a glider gliding 0.2 in 7
    t = 0.0
    for _ in range(1500):  # 30 s of the same glide: the low-passed slope settles at 0.2/7
        ap.command(point, t)
        ap.update(level_state(alt_m=50.0), t, 0.02)
        t += 0.02
    assert not ap.on_final  # 50 m up: the line to the point (1 in 2) is far too steep
    ap.update(level_state(alt_m=2.9), t, 0.02)  # 1 in 34 is steeper than 1 in 35
    assert not ap.on_final
    ap.update(level_state(alt_m=2.8), t, 0.02)  # 1 in 36: straight in
    assert ap.on_final
    ap.update(level_state(alt_m=20.0), t, 0.02)  # the decision stands
    assert ap.on_final
    ap.command(VelocitySetpoint(7.0, 0.0), t)  # until the setpoint changes kind
    assert not ap.on_final


def test_final_glide_pitches_for_the_descent_angle_to_the_point() -> None:
    def pitch_on_final(alt_m: float) -> float:
        ap = Autopilot(ENV)
        ap.command(PositionSetpoint(100.0, 0.0), 0.0)
        ap._final_course = 0.0  # already on final, flying north at the point
        ap.update(level_state(alt_m=alt_m, airspeed_m_s=9.0), 0.0, 0.02)  # room to slow down
        assert ap.on_final and ap.bank_cmd_rad == pytest.approx(0.0)
        return ap.pitch_cmd_rad

    # the glide (0.2 in 7) against the line to the point: above it -> nose down, below -> up
    assert pitch_on_final(6.0) < math.radians(-3.0) < pitch_on_final(1.0)


def test_final_glide_keeps_its_turn_side_with_the_point_behind() -> None:
    """Around ±180° the course error's sign flips with the smallest sway; a turn that followed it
    would bank left, right, left and fly straight on, away from the point (seed 4 once did, 100 m)."""
    ap = Autopilot(ENV)
    ap.command(PositionSetpoint(-100.0, 0.0), 0.0)  # straight behind a glider flying north
    ap._final_course = math.pi
    banks = []
    for k, sway in enumerate((0.01, -0.01, 0.01, -0.01)):  # heading a hair either side of north
        ap.update(level_state(alt_m=3.0, v_east_m_s=7.0 * sway), 0.02 * k, 0.02)
        banks.append(ap.bank_cmd_rad)
    assert all(b > 0.0 for b in banks) or all(b < 0.0 for b in banks), banks
    assert abs(banks[-1]) == pytest.approx(ENV.bank_max_rad)


def test_attitude_loop_signs_match_jsbsim() -> None:
    ap = Autopilot(ENV)
    # command a right bank and a pitch above the current one, at safe airspeed
    ap.command(AttitudeSetpoint(math.radians(30.0), math.radians(0.0)), 0.0)
    c = ap.update(level_state(airspeed_m_s=9.0), 0.0, 0.02)
    assert c.aileron > 0.0  # positive aileron rolls right
    assert c.elevator < 0.0  # negative elevator is nose up in JSBSim
    # sideslip from the right (beta > 0): rudder negative yaws the nose right on minisgs
    c = ap.update(level_state(airspeed_m_s=9.0, beta_rad=0.1), 0.02, 0.02)
    assert c.rudder < 0.0


def test_attitude_setpoint_bank_is_limited_and_pitch_respects_the_stall_margin() -> None:
    ap = Autopilot(ENV)
    ap.command(AttitudeSetpoint(math.radians(80.0), math.radians(15.0)), 0.0)
    ap.update(level_state(airspeed_m_s=ENV.airspeed_min_m_s), 0.0, 0.02)
    assert ap.bank_cmd_rad == pytest.approx(ENV.bank_max_rad)
    # at the minimum airspeed the pitch may not exceed the trim pitch: no zoom into a stall
    assert ap.pitch_cmd_rad <= ap.gains.pitch_trim_rad + 1e-12
    # at cruise and a modest pitch request, the request is honoured
    ap.command(AttitudeSetpoint(0.0, math.radians(-5.0)), 0.1)
    ap.update(level_state(airspeed_m_s=ENV.airspeed_cruise_m_s), 0.1, 0.02)
    assert ap.pitch_cmd_rad == pytest.approx(math.radians(-5.0))


def test_velocity_setpoint_speed_is_clamped_to_the_envelope() -> None:
    ap = Autopilot(ENV)
    ap.command(VelocitySetpoint(1.0, 0.0), 0.0)  # slower than the glider can fly
    ap.update(level_state(), 0.0, 0.02)
    assert ap.airspeed_cmd_m_s == ENV.airspeed_min_m_s
    ap.command(VelocitySetpoint(0.0, 40.0), 0.1)  # faster than it may fly
    ap.update(level_state(), 0.1, 0.02)
    assert ap.airspeed_cmd_m_s == ENV.airspeed_max_m_s


def test_airspeed_hold_pitches_up_when_fast() -> None:
    slow, fast = Autopilot(ENV), Autopilot(ENV)
    for ap in (slow, fast):
        ap.command(VelocitySetpoint(7.0, 0.0), 0.0)
    slow.update(level_state(airspeed_m_s=6.0), 0.0, 0.02)
    fast.update(level_state(airspeed_m_s=9.0), 0.0, 0.02)
    assert fast.pitch_cmd_rad > slow.pitch_cmd_rad


angles = st.floats(-math.pi, math.pi)
rates = st.floats(-5.0, 5.0)


@given(
    roll=angles, pitch=st.floats(-1.4, 1.4), yaw=angles, p=rates, q=rates, r=rates,
    v=st.floats(0.0, 40.0), beta=st.floats(-0.5, 0.5), qbar=st.floats(0.0, 500.0),
    n=st.floats(-1e4, 1e4), e=st.floats(-1e4, 1e4),
)
def test_controls_are_always_finite_and_normalised(
    roll: float, pitch: float, yaw: float, p: float, q: float, r: float, v: float,
    beta: float, qbar: float, n: float, e: float,
) -> None:
    s = level_state(north_m=n, east_m=e, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw,
                    roll_rate_rad_s=p, pitch_rate_rad_s=q, yaw_rate_rad_s=r, airspeed_m_s=v,
                    v_north_m_s=v * math.cos(yaw), v_east_m_s=v * math.sin(yaw),
                    beta_rad=beta, qbar_pa=qbar)
    for sp in (None, VelocitySetpoint(3.0, -4.0), AttitudeSetpoint(0.3, -0.1),
               PositionSetpoint(100.0, -50.0, 40.0)):
        ap = Autopilot(ENV)
        if sp is not None:
            ap.command(sp, 0.0)
        c = ap.update(s, 0.0, 0.02)
        for u in (c.aileron, c.elevator, c.rudder):
            assert math.isfinite(u) and -1.0 <= u <= 1.0
