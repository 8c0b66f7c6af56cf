"""Typed MAVLink against pymavlink's own encoding: every field in SI units survives the wire."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import (
    MAV_CMD_SIM_STEP,
    POSITION_ONLY,
    VELOCITY_ONLY,
    AttitudeTarget,
    GlobalPosition,
    PositionTarget,
    boot_ms,
    parse_touchdown,
    quaternion,
    roll_pitch,
    sim_step,
    touchdown_text,
)
from swarmlink.errors import ProtocolError

M = mavlink


def wire(msg: M.MAVLink_message) -> M.MAVLink_message:
    """Through real bytes and back, as a peer receives it."""
    (out,) = DatagramParser().feed(Encoder(7, 1).pack(msg))
    return out


@given(
    lat=st.floats(-90, 90), lon=st.floats(-180, 180), alt=st.floats(-400, 9000),
    v=st.floats(-300, 300), hdg=st.floats(0, 359.99),
)
def test_global_position_round_trips_to_the_wire_resolution(lat, lon, alt, v, hdg):
    pos = GlobalPosition(123_456, lat, lon, alt, alt - 100.0, v, -v, v / 10, hdg)
    back = GlobalPosition.from_mavlink(wire(pos.to_mavlink()))
    assert back.time_boot_ms == 123_456
    assert back.lat_deg == pytest.approx(lat, abs=0.6e-7) and back.lon_deg == pytest.approx(lon, abs=0.6e-7)
    assert back.alt_amsl_m == pytest.approx(alt, abs=0.6e-3)
    # velocities are int16 cm/s on the wire: they saturate at ±327.67 m/s
    assert back.v_north_m_s == pytest.approx(max(-327.68, min(327.67, v)), abs=0.006)
    assert back.heading_deg == pytest.approx(hdg, abs=0.006) and back.in_range


def test_unknown_heading_and_out_of_range_positions():
    pos = GlobalPosition(0, 91.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert pos.to_mavlink().hdg == 0xFFFF
    assert GlobalPosition.from_mavlink(pos.to_mavlink()).heading_deg is None
    assert not pos.in_range


def test_masks_are_mavproxys_guided_and_velocity_masks():
    assert POSITION_ONLY == 0b1101_1111_1000 and VELOCITY_ONLY == 0b1101_1100_0111


@pytest.mark.parametrize("mask", [POSITION_ONLY, VELOCITY_ONLY])
def test_position_target_as_setpoint_and_as_report(mask):
    t = PositionTarget(47.1, 8.2, 120.0, 3.0, -4.0, type_mask=mask, time_boot_ms=42)
    sp = wire(t.to_setpoint(3))
    assert sp.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" and sp.target_system == 3
    rep = wire(t.to_report())
    assert rep.get_type() == "POSITION_TARGET_GLOBAL_INT"
    for msg in (sp, rep):
        back = PositionTarget.from_mavlink(msg)
        assert back.uses_position == (mask == POSITION_ONLY) and back.uses_velocity == (mask == VELOCITY_ONLY)
        assert back.lat_deg == pytest.approx(47.1, abs=1e-7) and back.v_east_m_s == pytest.approx(-4.0)
        assert back.time_boot_ms == 42 and back.finite and back.in_range


@given(roll=st.floats(-1.5, 1.5), pitch=st.floats(-1.5, 1.5))
def test_attitude_target_round_trips_roll_and_pitch(roll, pitch):
    msg = wire(AttitudeTarget.from_euler(roll, pitch).to_mavlink(1))
    r, p = AttitudeTarget.from_mavlink(msg).roll_pitch()
    assert r == pytest.approx(roll, abs=1e-5) and p == pytest.approx(pitch, abs=1e-5)
    assert math.isclose(sum(v * v for v in quaternion(roll, pitch, 0.3)), 1.0)
    assert roll_pitch(tuple(quaternion(roll, pitch, 0.3))) == pytest.approx((roll, pitch), abs=1e-9)


@pytest.mark.parametrize(
    "q, mask, why",
    [
        ((math.nan, 0, 0, 0), 0, "non-finite"),  # a NaN in the quaternion
        ((2.0, 0, 0, 0), 0, "norm 2.000"),  # not a unit quaternion
        ((1.0, 0, 0, 0), M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE, "ignores the attitude"),
    ],
)
def test_unusable_attitudes_say_why(q, mask, why):
    with pytest.raises(ProtocolError, match=why):
        AttitudeTarget(q, mask).roll_pitch()


def test_boot_ms_is_whole_milliseconds_of_sim_time():
    assert [boot_ms(k * 0.01) for k in (29, 30, 1230, 123_456)] == [290, 300, 12_300, 1_234_560]
    assert boot_ms(2**32 / 1000 + 1.0) == 1000  # wraps as the uint32 field does


def test_sim_step_is_the_one_lock_step_command():
    msg = wire(sim_step(12.5, 4))
    assert (msg.command, msg.param1, msg.target_system) == (MAV_CMD_SIM_STEP, 12.5, 4)
    assert MAV_CMD_SIM_STEP == M.MAV_CMD_USER_1


def test_touchdown_text_fits_statustext_and_parses_back():
    text = touchdown_text(-38.1234567, 145.7654321, 488.04)
    assert len(text) <= 50 and parse_touchdown(text) == (-38.1234567, 145.7654321)
    assert parse_touchdown("touchdown soon") is None and parse_touchdown("landed") is None
