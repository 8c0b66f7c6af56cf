"""`swarmlink run` end to end: the default scenario in fast mode, its outputs opened with the tools
people have (pymavlink for the tlog, cantools for the CAN log), faults, and sitl mode (slow)."""

import json
import re
import subprocess
import sys
from pathlib import Path

import can
import pytest
from pymavlink import mavutil

from swarmlink import scenario
from swarmlink.can import decode
from swarmlink.orchestrator import run_fast
from swarmlink.processes import run_sitl

DEFAULT_TOML = (Path(scenario.__file__).parent / "data" / "default_scenario.toml").read_text()


def scenario_text(**subs: str) -> str:
    """The default scenario with some `key = value` lines replaced (key -> new value text)."""
    text = DEFAULT_TOML
    for key, value in subs.items():
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text, count=1)
        assert n == 1, key
    return text


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("default-fast")
    return out, run_fast(scenario.default(), out, progress=False)


def test_default_scenario_lands_every_unit_inside_and_apart(default_run):
    out, result = default_run
    m = result["metrics"]
    scn = scenario.default()
    assert m["units_deployed"] == scn.n_units == 12 and m["units_lost"] == 0
    assert m["inside_fraction"] == 1.0
    assert m["min_separation_m"] >= scn.controller.d_0_m
    assert m["stage_switch_alt_m"] is not None and 0 < m["stage_switch_alt_m"] < scn.units.alt_m
    assert 0 < m["packet_delivery_ratio"] <= 1 and m["radio_energy_mJ"] > 0
    saved = json.loads((out / "outcome.json").read_text())
    assert saved["metrics"] == m and saved["scenario"]["name"] == "default"
    assert all(u["touchdown"] is not None and u["inside"] for u in saved["units"])


def test_tlog_opens_with_pymavlink(default_run):
    out, _ = default_run
    mlog = mavutil.mavlink_connection(str(out / "flight.tlog"), dialect="common")
    kinds: dict[str, int] = {}
    touchdowns = 0
    while (msg := mlog.recv_match()) is not None:
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        touchdowns += msg.get_type() == "STATUSTEXT" and msg.text.startswith("touchdown")
    assert kinds.get("GLOBAL_POSITION_INT", 0) > 1000
    assert kinds.get("SET_POSITION_TARGET_GLOBAL_INT", 0) > 1000
    assert touchdowns == 12 and "BAD_DATA" not in kinds


def test_can_log_decodes_with_cantools(default_run):
    out, _ = default_run
    names: dict[str, int] = {}
    for msg in can.LogReader(str(out / "can.blf")):
        f = decode(msg)  # cantools with the shipped DBC (frame-id mask drops the node id)
        names[f.name] = names.get(f.name, 0) + 1
    assert {"RADIO_TX", "RADIO_RSSI", "RADIO_ACK", "RADIO_POSITION", "RADIO_STATUS"} <= set(names)


def test_tracks_csv_has_the_documented_columns(default_run):
    out, _ = default_run
    header = (out / "tracks.csv").read_text().splitlines()[0]
    assert header == "t,unit,lat,lon,alt,x,y,vx,vy,stage,setpoint,ref_x,ref_y"
    assert (out / "plot.png").stat().st_size > 20_000


def small(**subs: str) -> scenario.Scenario:
    base = {"alt_m": "80.0", "units": "5", "freeze_alt_m": "15.0", "time_limit_s": "400.0"}
    base.update(subs)
    return scenario.loads(scenario_text(**base), "small.toml")


def test_fast_mode_is_byte_identical_for_a_seed(tmp_path: Path):
    scn = small()
    run_fast(scn, tmp_path / "a", progress=False)
    run_fast(scn, tmp_path / "b", progress=False)
    assert (tmp_path / "a" / "outcome.json").read_bytes() == (tmp_path / "b" / "outcome.json").read_bytes()
    run_fast(scn.with_overrides(seed=2), tmp_path / "c", progress=False)
    assert (tmp_path / "a" / "outcome.json").read_bytes() != (tmp_path / "c" / "outcome.json").read_bytes()


def test_range_limited_links_fail_and_the_swarm_still_lands_inside(tmp_path: Path):
    # 120 m range: neighbours 60 m apart at release hear each other, the line's ends (240 m) do not
    result = run_fast(small(range_m="120.0"), tmp_path, progress=False)
    m = result["metrics"]
    assert m["packet_delivery_ratio"] < 0.9
    assert m["inside_fraction"] == 1.0


def test_a_lost_vehicle_is_recorded_and_the_others_land_inside(tmp_path: Path):
    from swarmlink.orchestrator import outcome
    from swarmlink.swarm import FastSwarm, Recorder, lost_units

    scn = small()
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec)
    while swarm.t_s < 30.0:
        swarm.step()
    swarm.kill(2)
    duration = swarm.run()
    rec.close()
    lost = lost_units(rec, swarm.dead)
    result = outcome(scn, rec, swarm.hub.delivered, swarm.hub.dropped, duration, lost)
    assert [u["lost"] for u in result["units"]] == [False, False, True, False, False]
    assert result["metrics"]["units_deployed"] == 4 and result["metrics"]["inside_fraction"] == 1.0


def test_check_and_run_reject_a_bad_scenario(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario_text(law='"direct"'))
    cli = [sys.executable, "-m", "swarmlink.cli"]
    r = subprocess.run([*cli, "run", str(bad), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 2 and "radio.law" in r.stderr and "mesh" in r.stderr
    bad.write_text(scenario_text(units="-3"))
    r = subprocess.run([*cli, "check", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and "areas[0].units" in r.stderr


@pytest.mark.slow
def test_sitl_mode_default_scenario_matches_fast_mode(tmp_path: Path, default_run):
    _, fast = default_run
    result = run_sitl(scenario.default(), tmp_path, progress=False)
    m = result["metrics"]
    assert m["units_lost"] == 0 and m["inside_fraction"] == 1.0 == fast["metrics"]["inside_fraction"]
    # same scenario and seed: the spread agrees within 20 % (wall-clock scheduling differs)
    assert abs(m["hex_ratio"] - fast["metrics"]["hex_ratio"]) <= 0.2 * fast["metrics"]["hex_ratio"]
    mlog = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"), dialect="common")
    n = 0
    while (msg := mlog.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        n += msg.get_srcSystem() in range(1, 13)
    assert n > 1000
    frames = [decode(f) for f in can.LogReader(str(tmp_path / "can.blf"))]
    assert len(frames) > 1000


@pytest.mark.slow
def test_sitl_mode_survives_a_killed_sitl(tmp_path: Path):
    scn_file = tmp_path / "small.toml"
    scn_file.write_text(scenario_text(alt_m="80.0", units="4", freeze_alt_m="15.0", speedup="4.0"))
    scn = scenario.load(scn_file)
    result = run_sitl(scn, tmp_path / "run", progress=False, kill_sitl_at={1: 20.0})
    assert [u["lost"] for u in result["units"]] == [False, True, False, False]
    assert result["metrics"]["inside_fraction"] == 1.0
    assert any(e["process"] == "sitl-2" and e["event"] == "killed" for e in result["events"])
    assert any(e["process"] == "sitl-2" and e["event"] == "died" for e in result["events"])

