"""A real ground station: MAVProxy (PyPI) connects to the SITL and shows the vehicle's position."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))


@pytest.mark.slow
def test_mavproxy_detects_the_vehicle_and_prints_its_position(tmp_path: Path, swarmlink_sitl) -> None:
    assert MAVPROXY is not None, "MAVProxy (PyPI: MAVProxy) must be installed in this venv"
    port = swarmlink_sitl(instance=2, station=False).address[1]
    if True:  # the SITL stops with the fixture
        mp = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpout:127.0.0.1:{port}",
             "--default-modules=", f"--state-basedir={tmp_path}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=tmp_path,
        )
        try:
            time.sleep(8.0)  # let it connect and see a few heartbeats (headless: stdin commands)
            assert mp.stdin is not None
            mp.stdin.write("status GLOBAL_POSITION_INT\n")
            mp.stdin.flush()
            time.sleep(3.0)
            mp.stdin.write("exit\n")
            mp.stdin.flush()
            out, _ = mp.communicate(timeout=30)
        finally:
            if mp.poll() is None:
                mp.kill()
                mp.wait()
    assert "Detected vehicle 3:1" in out  # instance 2 -> system id 3
    m = re.search(r"GLOBAL_POSITION_INT \{time_boot_ms : (\d+), lat : (-?\d+), lon : (-?\d+)", out)
    assert m is not None, out[-2000:]
    assert int(m.group(1)) > 0
    assert abs(int(m.group(2)) - 473977420) < 100_000  # degE7, near the default release point
    assert abs(int(m.group(3)) - 85455940) < 150_000
