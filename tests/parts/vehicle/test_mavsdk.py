"""A real ground station: MAVSDK (PyPI ``mavsdk`` 4, the native ctypes binding, asyncio API) finds
the SITL as an ArduPilot fixed wing, reads its telemetry and parameters, sets its modes, sends it
to a point with ``goto_location`` and steers it there with offboard position targets.

MAVSDK 4.1 names only some of ArduPlane's modes: CIRCLE (where a lone SITL starts) and GUIDED
(where a goto or offboard puts it) both read ``FlightMode.UNKNOWN`` in its telemetry, so those
modes are checked on the raw HEARTBEAT (``mavlink_direct``) instead. Each test runs its MAVSDK in
one ``asyncio.run``: every wait is bounded, and MAVSDK is destroyed (socket closed) at the end.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import AsyncGenerator, Awaitable, Callable
from contextlib import aclosing
from typing import Any, TypeVar

import pymap3d
import pytest
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, System, Vehicle
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.offboard import (
    OffboardAsync,
    OffboardError,
    OffboardResult,
    PositionGlobalYaw,
)
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FixType, FlightMode, TelemetryAsync

T = TypeVar("T")
RELEASE = (47.397742, 8.545594, 488.0)  # the SITL's default release point (lat, lon, terrain)
SPEEDUP = 4.0
WAIT_S = 20.0  # wall seconds a reply may take on a loaded machine
ARRIVE_S = 45.0  # wall seconds to glide 400 m (about 60 s of sim time, 180 s at this speedup)
PLANE_GUIDED, PLANE_LOITER, PLANE_RTL = 15, 12, 11  # HEARTBEAT.custom_mode, ArduPlane numbers
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1


def _point(north_m: float, east_m: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, *RELEASE)
    return float(lat), float(lon)


def _distance_m(pos: Any, lat: float, lon: float) -> float:
    """Horizontal distance from a MAVSDK telemetry Position to (lat, lon)."""
    n, e, _ = pymap3d.geodetic2ned(pos.latitude_deg, pos.longitude_deg, RELEASE[2],
                                   lat, lon, RELEASE[2])
    return math.hypot(n, e)


async def _first(gen: AsyncGenerator[T, None], cond: Callable[[T], bool] = lambda _: True,
                 timeout_s: float = WAIT_S) -> T:
    """The first item of a MAVSDK subscription that satisfies ``cond`` within ``timeout_s``; the
    subscription is closed (unsubscribed) either way."""
    async def scan() -> T:
        async with aclosing(gen):
            async for item in gen:
                if cond(item):
                    return item
        raise AssertionError("the subscription ended")

    return await asyncio.wait_for(scan(), timeout_s)


async def _heartbeat(system: System, cond: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
    """The next raw HEARTBEAT from the autopilot (as a dict of its fields) satisfying ``cond``."""
    direct = MavlinkDirectAsync(system)
    msg = await _first(direct.subscribe_message("HEARTBEAT"),
                       lambda m: m.component_id == 1 and cond(json.loads(m.fields_json)))
    return json.loads(msg.fields_json)


async def _circles(tel: TelemetryAsync, lat: float, lon: float, radius_m: float,
                   arrive_s: float = ARRIVE_S, stay_s: float = 6.0) -> float:
    """Wait until the glider is within ``radius_m`` of (lat, lon), then check it stays there for
    ``stay_s`` wall seconds (a 30 m orbit takes about 7 s at this speedup): the farthest seen."""
    await _first(tel.subscribe_position(), lambda p: _distance_m(p, lat, lon) < radius_m, arrive_s)
    farthest = 0.0
    loop = asyncio.get_running_loop()
    end = loop.time() + stay_s
    async with aclosing(tel.subscribe_position()) as positions:
        async for pos in positions:
            farthest = max(farthest, _distance_m(pos, lat, lon))
            if loop.time() >= end:
                break
    return farthest


def _fly(port: int, script: Callable[[System], Awaitable[T]], timeout_s: float = 60.0) -> T:
    """Run ``script`` as a MAVSDK ground station on the SITL at udp ``port`` (MAVSDK says hello
    first: ``udpout``), within ``timeout_s`` wall seconds; MAVSDK is destroyed whatever happens."""

    async def main() -> T:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mav:
            await mav.add_any_connection(f"udpout://127.0.0.1:{port}")
            system = await mav.first_autopilot(timeout_s=WAIT_S)
            assert system is not None, f"MAVSDK heard no autopilot on udp port {port}"
            return await asyncio.wait_for(script(system), timeout_s)

    return asyncio.run(main())


@pytest.mark.slow
def test_mavsdk_finds_an_ardupilot_glider_and_reads_it(swarmlink_sitl) -> None:
    """Discovery as MAVSDK does it for ArduPilot: system 3 is an ArduPilot fixed wing in the air,
    its position near the release point, its parameters read and set by name; MAVSDK's own mode
    switches (DO_SET_MODE with ArduPlane numbers) come back under MAVSDK's names."""
    sitl = swarmlink_sitl(instance=2, speedup=SPEEDUP, station=False)

    async def script(system: System) -> None:
        assert await system.get_system_id() == 3  # instance 2 -> system id 3
        assert await system.autopilot_type() == Autopilot.ARDUPILOT
        assert await system.vehicle_type() == Vehicle.FIXED_WING
        tel, param, action = TelemetryAsync(system), ParamAsync(system), ActionAsync(system)
        pos = await _first(tel.subscribe_position())
        assert _distance_m(pos, *RELEASE[:2]) < 150.0, vars(pos)
        assert 200.0 < pos.relative_altitude_m < 301.0, vars(pos)  # released 300 m up, gliding
        assert abs(pos.absolute_altitude_m - pos.relative_altitude_m - RELEASE[2]) < 1.0
        assert await _first(tel.subscribe_in_air()) is True
        home = await _first(tel.subscribe_home())
        assert _distance_m(home, *RELEASE[:2]) < 1.0 and abs(home.absolute_altitude_m - 488.0) < 1.0

        assert await param.get_param_float("ORBIT_RADIUS_M") == 30.0
        await param.set_param_float("ORBIT_RADIUS_M", 45.0)
        assert await param.get_param_float("ORBIT_RADIUS_M") == 45.0
        names = {p.name for p in (await param.get_all_params()).float_params}
        assert {"SP_TIMEOUT_S", "ORBIT_RADIUS_M", "BANK_MAX_DEG"} <= names, names

        await action.hold()  # ArduPlane LOITER
        await _first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        await action.return_to_launch()  # ArduPlane RTL
        await _first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH)
        hb = await _heartbeat(system, lambda f: f["custom_mode"] == PLANE_RTL)
        assert hb["autopilot"] == 3 and hb["type"] == 1  # ARDUPILOTMEGA, FIXED_WING

    _fly(sitl.address[1], script)


@pytest.mark.slow
def test_mavsdk_goto_location_sends_the_glider_to_the_point(swarmlink_sitl) -> None:
    """``action.goto_location`` 400 m east of the release (MAVSDK: DO_SET_MODE GUIDED, then
    DO_REPOSITION as COMMAND_INT): the glider reaches the point and then circles it on its 30 m
    orbit, in GUIDED."""
    sitl = swarmlink_sitl(instance=2, speedup=SPEEDUP, station=False)
    lat, lon = _point(0.0, 400.0)

    async def script(system: System) -> float:
        tel, action = TelemetryAsync(system), ActionAsync(system)
        pos = await _first(tel.subscribe_position())
        assert _distance_m(pos, lat, lon) > 300.0, vars(pos)
        await action.goto_location(lat, lon, pos.absolute_altitude_m, 0.0)
        hb = await _heartbeat(system, lambda f: f["custom_mode"] == PLANE_GUIDED)
        assert hb["base_mode"] & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return await _circles(tel, lat, lon, 80.0)

    farthest = _fly(sitl.address[1], script)
    assert farthest < 80.0, farthest


async def _start_offboard(offboard: OffboardAsync, target: PositionGlobalYaw) -> None:
    """Set the first target, then start offboard. MAVSDK 4.1 may drop a target set before
    ``start`` when a heartbeat that is not PX4's OFFBOARD arrives in between (start then fails with
    NO_SETPOINT_SET, MAVSDK PR #2927): more likely at a speedup, so that case is tried again."""
    for _ in range(3):
        await offboard.set_position_global(target)
        try:
            await offboard.start()
            return
        except OffboardError as err:
            if err.result != OffboardResult.NO_SETPOINT_SET:
                raise
    raise AssertionError("offboard.start() kept failing with NO_SETPOINT_SET")


@pytest.mark.slow
def test_mavsdk_offboard_position_target_steers_the_glider(swarmlink_sitl) -> None:
    """The documented MAVSDK offboard sequence: set a global position target 400 m west of the
    release (SET_POSITION_TARGET_GLOBAL_INT, position only), ``start`` (GUIDED), wait. The glider
    flies to the point and circles it; ``stop`` leaves it in HOLD (ArduPlane LOITER).

    MAVSDK 4.1 stops streaming the target 3 s after ``start`` on any autopilot whose HEARTBEAT
    does not show PX4's OFFBOARD mode; the glider holds a station's position target in GUIDED as
    it holds a goto, so it still gets there (before, it dropped the target after SP_TIMEOUT_S
    and circled 320 m short)."""
    sitl = swarmlink_sitl(instance=2, speedup=SPEEDUP, station=False)
    lat, lon = _point(0.0, -400.0)

    async def script(system: System) -> float:
        tel, offboard = TelemetryAsync(system), OffboardAsync(system)
        pos = await _first(tel.subscribe_position())
        await _start_offboard(offboard, PositionGlobalYaw(
            lat, lon, pos.relative_altitude_m, 0.0, PositionGlobalYaw.AltitudeType.REL_HOME))
        await _heartbeat(system, lambda f: f["custom_mode"] == PLANE_GUIDED)
        try:
            farthest = await _circles(tel, lat, lon, 80.0)
        except TimeoutError:
            p = await tel.position()
            raise AssertionError(f"still {_distance_m(p, lat, lon):.0f} m from the target; "
                                 f"offboard.is_active() = {await offboard.is_active()}") from None
        await offboard.stop()  # MAVSDK sets its HOLD: ArduPlane LOITER
        await _first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        await _heartbeat(system, lambda f: f["custom_mode"] == PLANE_LOITER)
        return farthest

    farthest = _fly(sitl.address[1], script)
    assert farthest < 80.0, farthest


@pytest.mark.slow
def test_mavsdk_reads_gps_airspeed_and_a_battery_that_is_absent(swarmlink_sitl) -> None:
    """GPS_RAW_INT and VFR_HUD reach MAVSDK's gps_info and fixedwing_metrics; the battery is
    absent as MAVLink says it (SYS_STATUS: UINT16_MAX mV, -1 cA, -1 %). MAVSDK 4.1 does not read
    UINT16_MAX as "unknown" there and shows 65.535 V, so the raw message is what is checked."""
    sitl = swarmlink_sitl(instance=2, speedup=SPEEDUP, station=False)

    async def script(system: System) -> None:
        tel = TelemetryAsync(system)
        gps = await _first(tel.subscribe_gps_info())
        assert gps.fix_type == FixType.FIX_3D and gps.num_satellites > 0, vars(gps)
        fw = await _first(tel.subscribe_fixedwing_metrics())
        assert 5.0 < fw.airspeed_m_s < 15.0, vars(fw)
        assert -3.0 < fw.climb_rate_m_s < 0.5, vars(fw)  # a glider sinks
        direct = MavlinkDirectAsync(system)
        msg = await _first(direct.subscribe_message("SYS_STATUS"), lambda m: m.component_id == 1)
        f = json.loads(msg.fields_json)
        assert (f["voltage_battery"], f["current_battery"], f["battery_remaining"]) == (65535, -1, -1)

    _fly(sitl.address[1], script)
