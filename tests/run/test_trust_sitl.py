"""A forger on the machine during a sitl-mode run: SIM_STEP to every SITL from its own socket
(any system id, target 0:0) is refused and counted, and the run completes with nobody lost."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import Encoder, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP
from swarmlink.adapters.mavlink.transport import UdpTransport

DEFAULT = (Path(scenario.__file__).parent.parent / "data" / "default_scenario.toml").read_text()
#: 2 units released 300 m west at 40 m: down within about a minute of sim time, at 5 sim s per
#: wall second (two units keep up; the forger's 2 s of SIM_STEPs fall well inside the flight)
QUICK = (DEFAULT.replace("units = 12", "units = 2").replace("alt_m = 260.0", "alt_m = 40.0")
         .replace("release_center_m = [-800.0, 0.0]", "release_center_m = [-300.0, 0.0]")
         .replace("speedup = 2.0", "speedup = 5.0"))


def _udp_ports(pid: int) -> list[int]:
    """The UDP ports process ``pid`` has bound (Linux /proc: its socket inodes in /proc/net/udp)."""
    inodes = set()
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:  # it exited meanwhile
        return []
    for fd in fds:
        try:
            target = fd.readlink().name
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        cols = line.split()
        if cols[9] in inodes:
            ports.append(int(cols[1].split(":")[1], 16))
    return ports


def _sitl_pids(marker: str) -> list[int]:
    out = subprocess.run(["pgrep", "-f", f"swarmlink.parts.vehicle.*{marker}"],
                         capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def test_a_foreign_sim_step_during_a_sitl_run_is_refused_and_nobody_is_lost(tmp_path: Path):
    file = tmp_path / "quick.toml"
    file.write_text(QUICK)
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "swarmlink", "run", str(file), "--mode", "sitl",
                          "--out", str(out), "--quiet"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 120.0
    ports: list[int] = []
    while len(ports) < 2 and p.poll() is None:  # both started and bound
        assert time.monotonic() < end, "the SITLs never started"
        time.sleep(0.2)
        ports = [port for pid in _sitl_pids(str(tmp_path)) for port in _udp_ports(pid)]
    assert len(ports) >= 2, ports
    enc = Encoder(1, 1)  # a unit's own system id: ids prove nothing
    with UdpTransport() as forger:
        for _ in range(10):
            for port in ports:
                step = mavlink.MAVLink_command_long_message(0, 0, MAV_CMD_SIM_STEP, 0, 3000.0,
                                                            0, 0, 0, 0, 0, 0)
                forger.send(enc.pack(step), ("127.0.0.1", port))
            time.sleep(0.2)
    _, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    result = json.loads((out / "outcome.json").read_text())
    m = result["metrics"]
    assert m["units_lost"] == 0 and m["units_deployed"] == 2
    assert m["duration_s"] < 1000.0  # nobody jumped to t = 3000 s
    assert result["rejected"]["sitl"]["sim_step_foreign"] >= 2, result["rejected"]
    assert result["sitl"]["speedup"] == 5.0
