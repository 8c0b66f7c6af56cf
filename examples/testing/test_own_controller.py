"""Worked example 2 (docs/testing.md): your own controller daemon flying a swarmlink glider SITL."""

from __future__ import annotations

import math
import sys
from pathlib import Path

DAEMON = Path(__file__).with_name("goto_daemon.py")


def test_my_daemon_brings_the_glider_to_its_point(swarmlink_sitl, swarmlink_processes):
    sitl = swarmlink_sitl(speedup=4)  # wall clock, 4× real time
    station = sitl.station
    start = station.wait_message("GLOBAL_POSITION_INT")
    lat0, lon0 = start.lat / 1e7, start.lon / 1e7
    # a point 300 m north and 300 m east of where the glider is now
    goal_lat = lat0 + 300.0 / 111_320.0
    goal_lon = lon0 + 300.0 / (111_320.0 * math.cos(math.radians(lat0)))
    daemon = swarmlink_processes.start("goto", [
        sys.executable, str(DAEMON), "--vehicle", sitl.url,
        "--lat", str(goal_lat), "--lon", str(goal_lon), "--alt-m", "100",
    ])  # fmt: skip
    assert daemon.ready["sysid"] == str(sitl.system_id)
    # ~425 m at 12 m/s takes about 40 s of the vehicle's time; position-only targets are
    # orbited on a 30 m circle, so 80 m is "there"
    station.wait_position_within(goal_lat, goal_lon, radius_m=80.0, timeout_s=120.0)
    station.wait_altitude(20.0, 400.0, timeout_s=5.0)  # and it is still flying
