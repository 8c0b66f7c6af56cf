"""A real ground station: MAVProxy (PyPI) connects to the SITL, shows the vehicle's position, names
its mode and steers it with ``guided``, driven through its stdin as a script would."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pymap3d
import pytest

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))


@pytest.mark.slow
def test_mavproxy_detects_the_vehicle_and_prints_its_position(tmp_path: Path, swarmlink_sitl) -> None:
    port = swarmlink_sitl(instance=2, station=False).address[1]
    # let it connect and see a few heartbeats, then ask (headless: commands on its stdin)
    out = _mavproxy(port, tmp_path, [(8.0, "status GLOBAL_POSITION_INT"), (2.0, "")])
    assert "Detected vehicle 3:1" in out  # instance 2 -> system id 3
    m = re.search(r"GLOBAL_POSITION_INT \{time_boot_ms : (\d+), lat : (-?\d+), lon : (-?\d+)", out)
    assert m is not None, out[-2000:]
    assert int(m.group(1)) > 0
    assert abs(int(m.group(2)) - 473977420) < 100_000  # degE7, near the default release point
    assert abs(int(m.group(3)) - 85455940) < 150_000


def _mavproxy(port: int, tmp_path: Path, script: list[tuple[float, str]]) -> str:
    """Run MAVProxy against udp ``port``: each (wait_s, line) waits, then types the line."""
    assert MAVPROXY is not None, "MAVProxy (PyPI: MAVProxy) must be installed in this venv"
    mp = subprocess.Popen(
        [sys.executable, MAVPROXY, f"--master=udpout:127.0.0.1:{port}", "--default-modules=",
         f"--state-basedir={tmp_path}"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path,
    )
    try:
        assert mp.stdin is not None
        for wait_s, line in [*script, (1.0, "exit")]:
            time.sleep(wait_s)
            mp.stdin.write(line + "\n")
            mp.stdin.flush()
        out, _ = mp.communicate(timeout=30)
    finally:
        if mp.poll() is None:
            mp.kill()
            mp.wait()
    return out


@pytest.mark.slow
def test_mavproxy_guided_steers_the_glider_to_the_point(tmp_path: Path, swarmlink_sitl) -> None:
    """``guided LAT LON ALT`` (MAVProxy's DO_REPOSITION) 400 m east of the release: MAVProxy
    names the modes, and 120 s of sim time later the glider circles the point on its 30 m orbit
    (the held target does not time out although MAVProxy sends nothing more)."""
    sitl = swarmlink_sitl(instance=2, speedup=4.0, station=False)
    lat, lon, _ = pymap3d.ned2geodetic(0.0, 400.0, 0.0, 47.397742, 8.545594, 488.0)
    out = _mavproxy(sitl.address[1], tmp_path, [
        (6.0, "module load mode"),
        (1.0, f"guided {lat:.7f} {lon:.7f} 100"),
        (30.0, "status GLOBAL_POSITION_INT"),
    ])
    assert "Detected vehicle 3:1 on link 0" in out
    assert "DO_REPOSITION: ACCEPTED" in out, out[-2000:]
    # MAVProxy names the modes: nothing flies a lone SITL, so it is in the failsafe's CIRCLE
    assert "CIRCLE> Mode CIRCLE" in out and "GUIDED> Mode GUIDED" in out
    m = re.findall(r"GLOBAL_POSITION_INT \{time_boot_ms : (\d+), lat : (-?\d+), lon : (-?\d+)", out)
    assert m, out[-2000:]
    t_ms, lat_e7, lon_e7 = (int(v) for v in m[-1])
    n, e, _ = pymap3d.geodetic2ned(lat_e7 * 1e-7, lon_e7 * 1e-7, 488.0, lat, lon, 488.0)
    assert t_ms > 100_000 and math.hypot(n, e) < 80.0, (t_ms, n, e)
