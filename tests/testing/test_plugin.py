"""swarmlink's pytest plugin: its fixtures start real components, its helpers assert on what they
do, and its teardown check catches what a test leaves running."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmlink import scenario
from swarmlink.adapters.can import encode
from swarmlink.adapters.contracts import SetpointKind, read_agent_track
from swarmlink.run.build import release_states
from swarmlink.testing.bus import assert_frames
from swarmlink.testing.leaks import live_children

HERE = Path(__file__).parent
ROOT = HERE.parent.parent
FIXTURES = ("swarmlink_can_bus", "swarmlink_can_db", "swarmlink_radios", "swarmlink_sitl",
            "swarmlink_agent", "swarmlink_swarm", "swarmlink_processes")
INNER_RUN_S = 300  # bound on a child pytest run of a few real components; never a speed check


def test_assert_frames_returns_matches_and_says_what_it_saw_instead(swarmlink_can_bus):
    tx = swarmlink_can_bus.open()
    for k in range(5):
        tx.send(encode("RADIO_POSITION", 7, x_m=float(k), y_m=0.0, z_m=10.0))
    got = assert_frames(swarmlink_can_bus.bus, "RADIO_POSITION", within_s=10, count=2,
                        where=lambda f: f["x_m"] >= 3.0)
    assert [f["x_m"] for f in got] == [3.0, 4.0] and got[0].node_id == 7
    tx.send(encode("RADIO_POSITION", 7, x_m=9.0, y_m=0.0, z_m=10.0))
    with pytest.raises(AssertionError, match=r"0 of 1 RADIO_TX .* seen: RADIO_POSITION ×1"):
        assert_frames(swarmlink_can_bus.bus, "RADIO_TX", within_s=1.0)


def test_radios_hear_each_other_and_a_move_changes_what_they_hear(swarmlink_can_bus,
                                                                  swarmlink_radios):
    radios = swarmlink_radios(2, law="fixed", positions_m=[(0, 0, 0), (2, 0, 0)])
    watch = swarmlink_can_bus.open(receive=("RADIO_RSSI",))

    def heard_by_2(f) -> bool:
        return f["transmitter"] == 1 and f["receiver"] == 2 and f["delivered"] == "delivered"

    near = assert_frames(watch, "RADIO_RSSI", within_s=10, count=3, where=heard_by_2)
    radios.move(2, 20.0, 0.0, 0.0)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and radios.positions_m[1, 0] != 20.0:
        time.sleep(0.05)
    assert radios.positions_m[1].tolist() == [20.0, 0.0, 0.0]
    far = assert_frames(watch, "RADIO_RSSI", within_s=10, count=3,
                        where=lambda f: heard_by_2(f) and f["rssi_dbm"] < near[0]["rssi_dbm"] - 10)
    # free space (η = 2): ten times the distance is 20 dB weaker, ± the shadowing and the
    # measurement noise of the default channel (σ 2 dB and 1 dB: 3σ of their sum ≈ 7 dB)
    drop = float(near[-1]["rssi_dbm"]) - float(far[-1]["rssi_dbm"])
    assert drop == pytest.approx(20.0, abs=7.0)
    radios.check()


def test_a_lockstepped_sitl_runs_its_clock_while_the_station_waits(swarmlink_sitl):
    sitl = swarmlink_sitl(lockstep=True)
    st = sitl.station
    first = st.wait_message("GLOBAL_POSITION_INT")
    t0 = st.sim_time_s
    low = st.wait_altitude(0.0, first.relative_alt / 1000.0 - 5.0, timeout_s=60.0)
    assert low.relative_alt <= first.relative_alt - 5000  # it sank 5 m
    assert st.sim_time_s > t0 + 1.0  # only the waits moved its time
    with pytest.raises(AssertionError, match="within 1 s of the vehicle's time"):
        st.wait_altitude(5000.0, 6000.0, timeout_s=1.0)  # a glider never climbs 5 km


def test_an_agent_flies_a_sitl_from_the_scenarios_release(swarmlink_sitl, swarmlink_agent,
                                                          tmp_path: Path):
    scn = scenario.default().with_overrides(units=2, speedup=4)
    sitl = swarmlink_sitl(speedup=4, release=release_states(scn)[0], station=False)
    tracks = tmp_path / "agent-1.csv"
    agent = swarmlink_agent(sitl.address, unit=0, args=["--units", 2, "--speedup", 4,
                                                         "--tracks", tracks])
    assert agent.ready["sysid"] == "1"
    deadline = time.monotonic() + 60.0  # wall bound on a loaded machine, not a speed check
    flown: list = []
    while time.monotonic() < deadline and len(flown) < 20:
        time.sleep(0.5)
        flown = [r for r in read_agent_track(tracks)[0] if r.setpoint == SetpointKind.POSITION]
    agent.stop()
    assert agent.proc.returncode == 0
    assert len(flown) >= 20  # 2 s of its vehicle's time at 10 Hz, each tick a position setpoint
    # its own position is the SITL's, released where the scenario says unit 1 starts
    z0 = scn.release_positions()[0]
    assert abs(flown[0].z - z0) < 100.0


INNER_LEAKS = '''
import socket, subprocess, sys, threading, time
import pytest

@pytest.fixture(scope="module")
def long_lived(swarmlink_processes_module):
    return swarmlink_processes_module

@pytest.fixture(scope="module")
def swarmlink_processes_module(tmp_path_factory):
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield proc
    proc.kill(); proc.wait()

def test_clean(swarmlink_processes, long_lived):
    assert long_lived.poll() is None  # a module-scoped child is not a leak of this test

def test_leaks_a_socket_and_a_thread(swarmlink_processes):
    test_leaks_a_socket_and_a_thread.sock = socket.socket()
    stop = threading.Event()
    threading.Thread(target=stop.wait, args=(30,), name="forgotten", daemon=True).start()

def test_leaks_a_process(swarmlink_processes):
    test_leaks_a_process.proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])

def test_not_checked_without_a_swarmlink_fixture():
    test_not_checked_without_a_swarmlink_fixture.sock = socket.socket()
'''


def test_teardown_fails_a_test_that_leaves_something_running(pytester: pytest.Pytester):
    pytester.makepyfile(test_inner=INNER_LEAKS)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", timeout=INNER_RUN_S)
    result.assert_outcomes(passed=4, errors=2)
    out = result.stdout.str()
    assert "test_leaks_a_socket_and_a_thread left running after teardown: thread 'forgotten'; socket" in out
    assert "test_leaks_a_process left running after teardown: child process" in out
    assert "time.sleep(30)" in out  # the leaked child's command line, for the reader
    assert "test_clean left running" not in out


def test_pytest_fixtures_lists_the_plugins_fixtures_with_their_docstrings(
    pytester: pytest.Pytester,
):
    result = pytester.runpytest_subprocess("--fixtures", timeout=INNER_RUN_S)
    out = result.stdout.str()
    for name in FIXTURES:
        assert f"{name}" in out, name
    assert "A fresh python-can-remote bus server on 127.0.0.1" in out
    assert "starts a JSBSim glider SITL" in out


def test_a_bus_interface_that_does_not_exist_skips_with_the_reason(pytester: pytest.Pytester):
    pytester.makepyfile(test_bus="def test_on_can(swarmlink_can_bus):\n    pass\n")
    result = pytester.runpytest_subprocess("--swarmlink-bus", "socketcan:nosuchcan0", "-rs",
                                           timeout=INNER_RUN_S)
    result.assert_outcomes(skipped=1)
    assert "no network interface 'nosuchcan0' here" in result.stdout.str()


def _run_user_project(python: str, tmp_path: Path) -> tuple[subprocess.CompletedProcess, list[int]]:
    """The user's test file, outside this tree, under ``python``'s pytest; the pids it saw."""
    project = tmp_path / "user-project"
    project.mkdir()
    shutil.copy(HERE / "user_project.py", project / "test_user.py")
    pids = project / "pids.json"
    env = {**os.environ, "SWARMLINK_USER_PIDS": str(pids)}
    env.pop("PYTEST_ADDOPTS", None)
    proc = subprocess.run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_user.py"],
                          cwd=project, env=env, capture_output=True, text=True, timeout=INNER_RUN_S)
    return proc, json.loads(pids.read_text()) if pids.exists() else []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def test_a_users_test_file_passes_and_leaves_no_process_behind(tmp_path: Path):
    before = live_children()
    proc, pids = _run_user_project(sys.executable, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed" in proc.stdout
    assert len(pids) == 2 and not any(_alive(p) for p in pids), pids
    assert live_children() <= before


@pytest.mark.slow
def test_in_a_fresh_venv_with_only_swarmlink_and_pytest(tmp_path: Path):
    """The acceptance of the plugin: installed from this tree into an empty virtual environment
    (no test extras), a user's test file outside the tree passes with the bus, radio and SITL
    fixtures, and no child process of that run is left alive."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    python = str(venv / "bin" / "python")
    pip = subprocess.run([python, "-m", "pip", "install", "-q", str(ROOT), "pytest"],
                         capture_output=True, text=True, timeout=900)
    assert pip.returncode == 0, pip.stderr[-2000:]
    freeze = subprocess.run([python, "-m", "pip", "freeze"], capture_output=True, text=True,
                            check=True).stdout
    assert "hypothesis" not in freeze and "MAVProxy" not in freeze  # only what swarmlink needs
    proc, pids = _run_user_project(python, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed" in proc.stdout
    assert len(pids) == 2 and not any(_alive(p) for p in pids), pids

