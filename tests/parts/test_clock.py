"""The clock interface: wall clock × speedup, the externally advanced lock-step clock, and the
clock that follows another process's reported time."""

from __future__ import annotations

import math
import threading

import pytest

from swarmlink.errors import ParameterError
from swarmlink.parts.clock import Clock, FollowClock, StepClock, WallClock
from swarmlink.parts.vehicle.airframe import InitialState
from swarmlink.parts.vehicle.node import make_node


class FakeMonotonic:
    """A monotonic source the test moves by hand (no sleeping, no wall-clock assertions)."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_every_clock_satisfies_the_protocol() -> None:
    assert isinstance(WallClock(), Clock)
    assert isinstance(StepClock(), Clock)
    assert isinstance(FollowClock(StepClock()), Clock)


def test_follow_clock_runs_on_between_reports_and_never_goes_back() -> None:
    mono = FakeMonotonic()
    base = WallClock(speedup=3.0, monotonic=mono)
    clock = FollowClock(base)
    assert clock.now_s() == 0.0 and clock.real_s_until(1.0) == math.inf  # nothing heard yet
    mono.t += 10.0
    clock.heard(100.0)  # the vehicle says t = 100 s
    assert clock.now_s() == 100.0
    mono.t += 0.5  # half a real second of silence at ×3
    assert clock.now_s() == pytest.approx(101.5)
    assert clock.real_s_until(103.0) == pytest.approx(0.5)
    clock.heard(100.0)  # a repeat of the last report re-anchors nothing
    assert clock.now_s() == pytest.approx(101.5)
    clock.heard(100.9)  # a report older than the run-on (the vehicle is behind): never back
    assert clock.now_s() == pytest.approx(101.5)
    mono.t += 1.0
    assert clock.now_s() == pytest.approx(103.9)  # on from the new report


def test_wall_clock_runs_at_speedup() -> None:
    mono = FakeMonotonic()
    clock = WallClock(speedup=20.0, monotonic=mono)
    assert clock.now_s() == 0.0
    mono.t += 0.5
    assert clock.now_s() == pytest.approx(10.0)
    # 10 s of sim time still to go at ×20 is 0.5 real seconds
    assert clock.real_s_until(20.0) == pytest.approx(0.5)
    assert clock.real_s_until(5.0) == 0.0


@pytest.mark.parametrize("speedup", [0.0, -1.0, float("nan"), float("inf")])
def test_wall_clock_rejects_bad_speedup(speedup: float) -> None:
    with pytest.raises(ParameterError):
        WallClock(speedup)


def test_step_clock_moves_only_when_advanced_and_never_back() -> None:
    clock = StepClock()
    assert clock.now_s() == 0.0
    assert math.isinf(clock.real_s_until(0.01))  # only an advance can get there
    assert clock.advance(0.25) == 0.25
    assert clock.advance_to(1.0) == 1.0
    assert clock.advance_to(0.5) == 1.0  # a repeated/late step is harmless
    assert clock.real_s_until(1.0) == 0.0
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ParameterError):
            clock.advance(bad)


def test_step_clock_wakes_a_waiter_in_another_thread() -> None:
    clock = StepClock()
    reached: list[bool] = []
    waiter = threading.Thread(target=lambda: reached.append(clock.wait_until(2.0, timeout_s=30.0)))
    waiter.start()
    clock.advance_to(1.0)
    clock.advance_to(2.0)
    waiter.join(timeout=30.0)
    assert reached == [True]
    assert clock.wait_until(3.0, timeout_s=0.0) is False


def test_lock_stepped_sitl_runs_exactly_to_the_external_clock() -> None:
    """In one process the orchestrator calls advance(dt); the SITL runs to that time, no further."""
    clock = StepClock()
    node = make_node(InitialState(47.0, 8.0, 300.0), clock)
    assert node.advance() == 0 and node.time_s == 0.0  # nothing without a step
    clock.advance(0.5)
    assert node.advance() == 50  # 100 Hz FDM: exactly 50 ticks
    assert node.time_s == pytest.approx(0.5)
    assert node.advance() == 0  # idempotent until the next step
    for _ in range(20):
        clock.advance(0.05)
        node.advance()
    assert node.time_s == pytest.approx(1.5)
    assert node.glider.fdm["simulation/sim-time-sec"] == pytest.approx(1.5)


def test_two_lock_stepped_sitls_are_deterministic() -> None:
    """Same start, same steps: the same flight, bit for bit (fast mode's promise)."""
    samples = []
    for _ in range(2):
        clock = StepClock()
        node = make_node(InitialState(47.0, 8.0, 300.0, heading_deg=40.0), clock)
        clock.advance(20.0)
        node.advance()
        tm = node.glider.telemetry()
        samples.append((tm.lat_deg, tm.lon_deg, tm.alt_m, tm.state.roll_rad))
    assert samples[0] == samples[1]
