"""A user's own test file, as it would sit in their project (copied to a temporary directory and
run by pytest in a child process): it knows swarmlink only as the installed plugin and package."""

from __future__ import annotations

import json
import os
from pathlib import Path

from swarmlink.testing.bus import assert_frames

PIDS = Path(os.environ.get("SWARMLINK_USER_PIDS", "pids.json"))


def test_two_radios_and_a_glider(swarmlink_can_bus, swarmlink_radios, swarmlink_sitl):
    radios = swarmlink_radios(2, law="fixed", positions_m=[(0, 0, 0), (5, 0, 0)])
    rssi = assert_frames(swarmlink_can_bus.bus, "RADIO_RSSI", within_s=10,
                         where=lambda f: f["transmitter"] == 1 and f["receiver"] == 2)
    assert -90.0 < rssi[0]["rssi_dbm"] < -50.0
    sitl = swarmlink_sitl(lockstep=True)
    gp = sitl.station.wait_altitude(0.0, 10_000.0, timeout_s=2.0)
    assert gp.get_srcSystem() == sitl.system_id
    radios.check()
    pids = [swarmlink_can_bus.server.proc.pid, sitl.child.proc.pid]
    PIDS.write_text(json.dumps(pids))
