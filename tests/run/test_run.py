"""`swarmlink run` end to end: the default scenario in fast mode, its outputs opened with the tools
people have (pymavlink for the tlog, cantools for the CAN log), faults, and sitl mode (slow)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import can
import numpy as np
import pytest
from PIL import Image
from pymavlink import mavutil

from swarmlink import scenario
from swarmlink.adapters.can import decode
from swarmlink.adapters.contracts import (
    HubCounters,
    RadioCounters,
    SetpointKind,
    TickRecord,
    read_tracks,
)
from swarmlink.laws import metrics
from swarmlink.run import pictures
from swarmlink.run.fast import FastSwarm, run_fast
from swarmlink.run.outputs import summary
from swarmlink.run.recording import Recorder
from swarmlink.run.scoring import KEEP_UP_RATIO, keeping_up, lost_units, outcome
from swarmlink.run.sitl import run_sitl


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The default run, on two processes: a run's outputs are one process's byte for byte (a slow
    test below compares them on a whole short flight), and the suite's longest setup took a fifth
    less wall (70 → 54 s in one slow hour on 2 cores)."""
    out = tmp_path_factory.mktemp("default-fast")
    return out, run_fast(scenario.default(), out, progress=False, workers=2)


def test_default_scenario_lands_every_unit_inside_and_apart(default_run):
    out, result = default_run
    m = result["metrics"]
    scn = scenario.default()
    assert m["units_deployed"] == scn.n_units == 12 and m["units_lost"] == 0
    assert m["inside_fraction"] == 1.0
    assert m["min_separation_m"] >= scn.controller.d_0_m
    # altitude layers keep the gliders d_0 apart in the air too (docs/theory.md §17)
    assert m["min_air_separation_m"] >= scn.controller.d_0_m and result["problems"] == []
    top = scn.release_altitudes_m().max()
    assert m["stage_switch_alt_m"] is not None and 0 < m["stage_switch_alt_m"] < top
    # the network held up: no unit went without hearing a peer, so no event; none needed the
    # fallback switch either
    assert result["events"] == []
    assert {u["stage_switch"]["by"] for u in result["units"]} <= {"evidence", "heard"}
    assert 0 < m["packet_delivery_ratio"] <= 1 and m["radio_energy_mJ"] > 0
    saved = json.loads((out / "outcome.json").read_text())
    assert saved["metrics"] == m and saved["scenario"]["name"] == "default"
    assert all(u["touchdown"] is not None and u["inside"] for u in saved["units"])
    # nothing went wrong on the ground; in the air the gliders' orbits still pass closer than d_0
    # (no deconfliction yet, README "Separation in the air"), and the outcome says so
    kinds = {p["problem"] for p in saved["problems"]}
    assert kinds <= {"air_conflicts"}
    assert (m["air_conflicts"] > 0) == ("air_conflicts" in kinds) == (len(saved["air_conflicts"]) > 0)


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


def test_a_fast_tlog_is_dated_from_the_scenarios_start_utc(default_run, scenario_text):
    """Sim time 0 is scenario.start_utc (2026-01-01T00:00:00Z by default) in the tlog's stamps
    and in SYSTEM_TIME, so mavlogdump and MAVExplorer show dates, not 1970."""
    out, _ = default_run
    epoch = datetime(2026, 1, 1, tzinfo=UTC).timestamp()
    mlog = mavutil.mavlink_connection(str(out / "flight.tlog"), dialect="common")
    first = mlog.recv_match(type="GLOBAL_POSITION_INT")
    assert epoch <= first._timestamp < epoch + 1.0
    mlog = mavutil.mavlink_connection(str(out / "flight.tlog"), dialect="common")
    st = mlog.recv_match(type="SYSTEM_TIME")
    assert st.time_unix_usec / 1e6 == pytest.approx(epoch + st.time_boot_ms / 1e3, abs=1e-3)
    # the recorder stamps a datagram when it takes it, at the next controller step (0.1 s)
    assert 0 <= st._timestamp - st.time_unix_usec / 1e6 <= 0.1 + 1e-6
    # another instant, as a TOML date-time with an offset: the same flight, dated then
    scn = scenario.loads(scenario_text(start_utc="2009-03-01T09:30:00+10:00"), "s.toml")
    assert scn.start_utc == datetime(2009, 2, 28, 23, 30, tzinfo=UTC)
    assert scn.to_dict()["start_utc"] == "2009-02-28T23:30:00Z"


def test_the_default_run_is_drawn_and_its_folder_holds_its_film(default_run, tmp_path):
    """plot.png and timeline.png come with every run; the film is off by default (it takes
    longer than the run), and the folder holds what it needs: tracks.csv, can.blf, outcome.json.
    Cut to 24 frames here (a test's time); ``animation = true`` draws the whole run's 240."""
    out, result = default_run
    assert (out / "plot.png").exists() and (out / "timeline.png").exists()
    assert not any(out.glob("animation.*"))
    tracks = read_tracks(out / "tracks.csv")
    assert {k for k, _ in tracks} == set(range(12))
    film = pictures.animate(scenario.default(), tracks, result, out / "can.blf", tmp_path,
                            frames_max=24)
    assert film.stat().st_size > 100_000
    if film.suffix == ".gif":  # no ffmpeg: Pillow's GIF, whose frames we can count
        with Image.open(film) as im:
            assert im.n_frames == 24


def test_can_log_decodes_with_cantools(default_run):
    out, _ = default_run
    names: dict[str, int] = {}
    for msg in can.LogReader(str(out / "can.blf")):
        f = decode(msg)  # cantools with the shipped DBC (frame-id mask drops the node id)
        names[f.name] = names.get(f.name, 0) + 1
    assert {"RADIO_TX", "RADIO_RSSI", "RADIO_LINK", "RADIO_POSITION", "RADIO_STATUS"} <= set(names)
    assert "RADIO_ACK" not in names  # the mesh carries its feedback in the beacons


def test_tracks_csv_has_the_documented_columns(default_run):
    out, _ = default_run
    header = (out / "tracks.csv").read_text().splitlines()[0]
    assert header == "t,unit,lat,lon,alt,x,y,vx,vy,stage,setpoint,ref_x,ref_y,peers_known,peers_heard"
    assert (out / "plot.png").stat().st_size > 20_000


def test_parquet_tracks_hold_what_the_csv_holds(tmp_path: Path, small_scenario):
    import pandas as pd  # the [parquet] extra: the test extras install it

    # 40 sim s of two units: 800 rows of every column; the format does not need the landing
    run_fast(small_scenario(units="2", tracks='"parquet"', time_limit_s="40.0"), tmp_path / "pq",
             progress=False)
    run_fast(small_scenario(units="2", time_limit_s="40.0"), tmp_path / "csv", progress=False)
    pq = pd.read_parquet(tmp_path / "pq" / "tracks.parquet")
    csv_ = pd.read_csv(tmp_path / "csv" / "tracks.csv")
    assert list(pq.columns) == list(csv_.columns) and len(pq) == len(csv_) > 100
    pd.testing.assert_frame_equal(pq, csv_, check_dtype=False)


def test_parquet_tracks_without_pyarrow_are_refused_on_load(
    monkeypatch: pytest.MonkeyPatch, small_scenario
):
    """pyarrow cannot be uninstalled under a running test: find_spec stands in for its absence."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))
    with pytest.raises(scenario.ScenarioError, match=r"outputs.tracks = \"parquet\" needs pyarrow"):
        small_scenario(tracks='"parquet"')


def test_fast_mode_is_byte_identical_for_a_seed(tmp_path: Path, small_scenario):
    """The first 90 s of three units (every part has run by then: gathering, radio, hub), once in
    one process and once with each unit in a process of its own (``--workers 3``)."""
    scn = small_scenario(units="3", time_limit_s="90.0")
    run_fast(scn, tmp_path / "a", progress=False)
    run_fast(scn, tmp_path / "b", progress=False, workers=3)
    for name in ("outcome.json", "tracks.csv", "flight.tlog", "can.blf"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    run_fast(scn.with_overrides(seed=2), tmp_path / "c", progress=False)
    assert (tmp_path / "a" / "outcome.json").read_bytes() != (tmp_path / "c" / "outcome.json").read_bytes()


def test_range_limited_links_fail_and_the_swarm_still_lands_inside(
    tmp_path: Path, small_scenario
):
    # 120 m range: neighbours 60 m apart at release hear each other, the line's ends (240 m) do not
    result = run_fast(small_scenario(range_m="120.0"), tmp_path, progress=False)
    m = result["metrics"]
    assert m["packet_delivery_ratio"] < 0.9
    assert m["inside_fraction"] == 1.0


def test_a_lost_vehicle_is_recorded_and_the_others_land_inside(tmp_path: Path, small_scenario):
    scn = small_scenario()
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec)
    while swarm.t_s < 30.0:
        swarm.step()
    swarm.kill(2)
    duration = swarm.run()
    rec.close()
    lost = lost_units(rec, swarm.dead)
    result = outcome(scn, rec, swarm.hub.counters(), duration, lost)
    assert [u["lost"] for u in result["units"]] == [False, False, True, False, False]
    assert all(u["inside"] for u in result["units"] if not u["lost"])
    # the lost unit is not inside: 4 of 5, and the outcome names it
    assert result["metrics"]["units_deployed"] == 4 and result["metrics"]["inside_fraction"] == 0.8
    assert [(p["problem"], p["units"]) for p in result["problems"]] == [("units_lost", [3])]


def test_the_swarm_network_dies_mid_flight_and_the_formation_still_lands_apart(
    tmp_path: Path, small_scenario
):
    """The hub stops relaying 40 s after release, in stage 1: each agent holds its reference
    inside the area (or steps in, then holds). Alone, each used to run to the centre and the five
    landed 0.14 m apart with inside_fraction 1.0 and nothing said (docs/theory.md §17)."""
    scn = small_scenario()
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec)
    while swarm.t_s < 40.0:
        swarm.step()
    swarm.kill_network()
    duration = swarm.run()
    swarm.close()
    rec.close()
    result = outcome(scn, rec, swarm.hub.counters(), duration, lost_units(rec, swarm.dead))
    m = result["metrics"]
    assert m["inside_fraction"] == 1.0 and m["units_lost"] == 0
    assert m["min_separation_m"] >= scn.controller.d_0_m, m["min_separation_m"]  # measured 27.7 m
    lost = [e for e in result["events"] if e["event"] == "network_lost"]
    assert sorted(e["unit"] for e in lost) == [1, 2, 3, 4, 5]
    assert all(40.0 < e["t_s"] <= 40.0 + scn.controller.peer_age_limit_s + 0.5 for e in lost)
    assert not [e for e in result["events"] if e["event"] == "network_restored"]
    # stage 1 never ended by evidence: the fallback switched every unit, at switch_by_s
    assert {u["stage_switch"]["by"] for u in result["units"]} == {"fallback"}
    assert m["stage_switch_t_s"] == pytest.approx(m["switch_by_s"], abs=0.1)
    assert result["problems"] == []  # landed inside and apart: a warning, not a failure
    assert "WARNING: the swarm network was lost by 5 of 5 units" in summary(scn, result, tmp_path,
                                                                            "fast")


def test_check_and_run_reject_a_bad_scenario(tmp_path: Path, scenario_text):
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario_text(law='"direct"'))
    cli = [sys.executable, "-m", "swarmlink"]
    r = subprocess.run([*cli, "run", str(bad), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 2 and "radio.law" in r.stderr and "mesh" in r.stderr
    bad.write_text(scenario_text(units="-3"))
    r = subprocess.run([*cli, "check", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and "areas[0].units" in r.stderr


def _reference_hex(out_dir: Path) -> float:
    """Hex ratio of every unit's last reference point (tracks.csv), in the default area."""
    last: dict[str, complex] = {}
    with open(out_dir / "tracks.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            last[row["unit"]] = complex(float(row["ref_x"]), float(row["ref_y"]))
    area = scenario.default().formation_areas()[0]  # the real area, not the guarded one
    return metrics.hex_ratio(area.contour, np.array(list(last.values())))


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt_run(tmp_path: Path, *args: str, sig: int = signal.SIGINT) -> tuple[int, str, Path]:
    """``swarmlink run`` as a user starts it, stopped with ``sig`` (to it alone; Ctrl-C's SIGINT
    by default) once its tlog, in the staging folder beside ``--out``, has grown past 20 kB, i.e.
    mid-flight; its exit code, its stdout and its run folder."""
    out = tmp_path / "run"
    # a shell's background job inherits SIGINT ignored, and Python then keeps it ignored: give the
    # run Ctrl-C as a terminal would, whoever started pytest
    p = subprocess.Popen([sys.executable, "-m", "swarmlink", "run", *args, "--out", str(out),
                          "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_default_sigint)
    end = time.monotonic() + 120.0
    while p.poll() is None:
        tlogs = list(tmp_path.glob(".run.*.partial/flight.tlog"))
        if tlogs and tlogs[0].stat().st_size > 20_000:
            break
        assert time.monotonic() < end, "the run never got going"
        time.sleep(0.1)
    assert p.poll() is None, p.communicate()  # still flying when interrupted
    assert not out.exists()  # the run folder appears when the run is over
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=120.0)
    assert "Traceback" not in stderr, stderr
    return p.returncode, stdout, out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_stop_signal_in_fast_mode_writes_and_scores_what_was_recorded(tmp_path: Path, sig):
    rc, stdout, out = _interrupt_run(tmp_path, "--mode", "fast", "--units", "4", sig=sig)
    assert rc == 128 + sig  # as a shell reports a command its signal stopped (130, 143)
    result = json.loads((out / "outcome.json").read_text())
    assert result["interrupted_by"] == signal.Signals(sig).name
    t_stop = result["interrupted_at_s"]
    assert 0.0 < t_stop < 100.0  # long before any touchdown (the default run lands at ~285 s)
    assert result["metrics"]["duration_s"] == t_stop and result["metrics"]["units_lost"] == 4
    with open(out / "tracks.csv", newline="") as fh:
        t = [float(row["t"]) for row in csv.DictReader(fh)]
    assert t and max(t) <= t_stop + 1e-6  # the tracks up to the interrupt, nothing invented
    assert "INTERRUPTED at t = " in stdout and (out / "plot.png").exists()


def test_ctrl_c_in_sitl_mode_stops_every_child_and_writes_the_outcome(tmp_path: Path):
    rc, stdout, out = _interrupt_run(tmp_path, "--mode", "sitl", "--units", "2")
    assert rc == 130
    result = json.loads((out / "outcome.json").read_text())
    assert result["interrupted_at_s"] > 0.0 and "INTERRUPTED" in stdout
    # no child outlives the run: each was started with a path inside the run's staging folder
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout
    assert left.strip() == "", left


def test_sigkill_of_the_orchestrator_takes_its_children_with_it(tmp_path: Path):
    """Nothing gets to clean up after SIGKILL: the children go because the kernel tells them."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "swarmlink", "run", "--mode", "sitl", "--units",
                          "2", "--out", str(out), "--quiet"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    end = time.monotonic() + 120.0
    while p.poll() is None and not list(tmp_path.glob(".run.*.partial/agent-2.csv")):
        assert time.monotonic() < end, "the swarm never started"
        time.sleep(0.2)
    (staging,) = tmp_path.glob(".run.*.partial")
    kids = subprocess.run(["pgrep", "-f", str(staging)], capture_output=True, text=True).stdout
    assert len(kids.split()) >= 4, kids  # hub, radio host, 2 SITLs, 2 agents: started
    p.kill()
    p.wait(10)
    time.sleep(5.0)
    left = subprocess.run(["pgrep", "-f", str(staging)], capture_output=True, text=True).stdout
    assert left.strip() == "", left


@pytest.mark.slow
def test_a_whole_run_on_two_workers_writes_what_one_process_writes(tmp_path: Path, scenario_text):
    """``swarmlink run --workers 2`` against one process, a whole flight to the last touchdown
    (five units from 160 m, through the stage switch by evidence): the worker's flight ahead must
    stop with the run, and every output is one process's, byte for byte. The default-run fixture
    runs on two workers on this account."""
    scn_file = tmp_path / "small.toml"
    scn_file.write_text(scenario_text(units__alt_m="160.0", units="5", freeze_alt_m="15.0"))
    cmd = [sys.executable, "-m", "swarmlink", "run", str(scn_file), "--quiet", "--out"]
    for out, extra in (("one", []), ("two", ["--workers", "2"])):
        done = subprocess.run([*cmd, str(tmp_path / out), *extra], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "one" / "outcome.json").read_text())["metrics"]["units_lost"] == 0
    for name in ("flight.tlog", "can.blf", "tracks.csv", "outcome.json"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name


@pytest.mark.slow
def test_sitl_mode_default_scenario_matches_fast_mode(tmp_path: Path, default_run):
    fast_dir, fast = default_run
    result = run_sitl(scenario.default(), tmp_path, progress=False)
    m = result["metrics"]
    # the comparison below means something only if every process kept up with the speedup
    kept = {k: result["sitl"][k] for k in ("agent_tick_ratio", "radio_tx_ratio")}
    assert all(r is not None and r >= KEEP_UP_RATIO for r in kept.values()), kept
    cores = result["sitl"]["cores_used"]  # where the CPU went: every kind of process, some
    assert set(cores) == {"canbus", "hub", "sitl", "agent", "radiohost", "run"}, cores
    assert all(v > 0 for v in cores.values()) and sum(cores.values()) <= os.cpu_count(), cores
    assert m["units_lost"] == 0 and m["inside_fraction"] == 1.0 == fast["metrics"]["inside_fraction"]
    # the radio layer's figures come from the radio host's counters; the same 12 radios listening
    # for the same ~284 sim s spend the same energy (RX current dominates), 5 % for the run length
    assert m["radio_energy_mJ"] == pytest.approx(fast["metrics"]["radio_energy_mJ"], rel=0.05)
    # Same scenario and seed: the touchdowns' hex ratio within 20 % (process timing changes the
    # formation a little). The gliders land on their frozen reference points (the SITL's final
    # glide: the README gives how close, over seeds 1–8), so the touchdowns' hex ratio follows the
    # references' and sitl differs from fast mode only by the formation the controllers built.
    # That is checked too, also at 20 %.
    fast_ref, sitl_ref = _reference_hex(fast_dir), _reference_hex(tmp_path)
    assert abs(sitl_ref - fast_ref) <= 0.2 * fast_ref, (sitl_ref, fast_ref)
    fast_hex = fast["metrics"]["hex_ratio"]
    assert abs(m["hex_ratio"] - fast_hex) <= 0.2 * fast_hex, (m["hex_ratio"], fast_hex)
    mlog = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"), dialect="common")
    n = 0
    while (msg := mlog.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        n += msg.get_srcSystem() in range(1, 13)
    assert n > 1000
    frames = [decode(f) for f in can.LogReader(str(tmp_path / "can.blf"))]
    assert len(frames) > 1000


@pytest.mark.slow
def test_sitl_mode_survives_a_killed_sitl(tmp_path: Path, scenario_text):
    scn_file = tmp_path / "small.toml"
    scn_file.write_text(scenario_text(units__alt_m="80.0", units="4", freeze_alt_m="15.0", speedup="4.0"))
    scn = scenario.load(scn_file)
    result = run_sitl(scn, tmp_path / "run", progress=False, kill_at={"sitl-2": 20.0})
    assert [u["lost"] for u in result["units"]] == [False, True, False, False]
    assert all(u["inside"] for u in result["units"] if not u["lost"])
    assert result["metrics"]["inside_fraction"] == 0.75  # the lost unit is not inside
    assert any(e["process"] == "sitl-2" and e["event"] == "killed" for e in result["events"])
    assert any(e["process"] == "sitl-2" and e["event"] == "died" for e in result["events"])
    assert {e["unit"] for e in result["events"] if e.get("process") == "sitl-2"} == {2}


#: six units released at 120–195 m (15 m layers), a freeze at 15 m: a short flight (~220 sim s)
#: that still crosses stage 1 into the area; at speedup 6 its processes use about the default
#: run's share of 2 cores at speedup 2
SITL_SHORT = {"units": "6", "units__alt_m": "120.0", "freeze_alt_m": "15.0", "speedup": "6.0"}


@pytest.mark.slow
@pytest.mark.parametrize("child", ["hub", "radiohost", "canbus"])
def test_sitl_mode_survives_the_swarm_network_dying(tmp_path: Path, scenario_text, child: str):
    """SIGKILL of the hub, of the radio host or of the CAN bus server 40 s into the flight: no
    peer is heard any more (a dead radio layer ages every link out at the hub), each agent holds
    its reference inside the area, and the swarm lands inside and apart, the loss on record."""
    scn_file = tmp_path / "short.toml"
    scn_file.write_text(scenario_text(**SITL_SHORT))
    scn = scenario.load(scn_file)
    assert scn.units.alt_m == 120.0
    result = run_sitl(scn, tmp_path / "run", progress=False, kill_at={child: 40.0})
    m = result["metrics"]
    assert m["units_lost"] == 0 and m["inside_fraction"] == 1.0
    assert m["min_separation_m"] >= scn.controller.d_0_m, m["min_separation_m"]
    events = result["events"]
    assert any(e.get("process") == child and e["event"] == "killed" and e["unit"] is None
               for e in events)
    lost = {e["unit"] for e in events if e["event"] == "network_lost"}
    assert lost == set(range(1, 7)), events
    assert all(e["t_s"] > 40.0 for e in events if e["event"] == "network_lost")



def test_keeping_up_ratios_and_the_summary_warning(tmp_path: Path, small_scenario):
    scn = small_scenario(units="2")
    rec = Recorder(tmp_path, scn)
    for k, period in ((0, 0.1), (1, 0.2)):  # unit 1 ticked at half the controller rate
        for t in np.arange(0.0, 100.0, period):
            record = TickRecord(float(t), 0j, 50.0, 0j, 0j, 0j, 2, SetpointKind.POSITION, 1, 1)
            rec.tracks.append((k, record))
    rec.can_log.radio_tx[:] = (100, 50)  # unit 1's radio sent half the packets due in 100 s
    rec.close()
    ratios = keeping_up(rec, scn, 100.0)  # the radio host's counters span 100 sim s
    assert ratios == {"agent_tick_ratio": pytest.approx(0.5, abs=0.01), "radio_tx_ratio": 0.5}
    # by the radio host's own clock 200 s passed: unit 1 then made a quarter of its packets
    assert keeping_up(rec, scn, 200.0)["radio_tx_ratio"] == 0.25
    assert keeping_up(rec, scn, None)["radio_tx_ratio"] is None  # no counters: unknown, not 0
    result = {"metrics": dict.fromkeys(("units_deployed", "units_lost", "inside_fraction",
              "min_separation_m", "hex_ratio", "coverage_fraction", "stage_switch_t_s",
              "stage_switch_alt_m", "release_altitude_bound_m", "packet_delivery_ratio",
              "packets_delivered", "packets_dropped", "radio_energy_mJ", "duration_s")),
              "sitl": {"speedup": 3.0, "real_time_factor": 3.0, **ratios}}  # fmt: skip
    assert "did not keep up at speedup 3.0" in summary(scn, result, tmp_path, "sitl")
    result["sitl"].update(agent_tick_ratio=1.0, radio_tx_ratio=0.99)
    assert "WARNING" not in summary(scn, result, tmp_path, "sitl")



def test_radio_counters_fill_the_recorder_and_a_missing_file_is_unknown(
    tmp_path: Path, small_scenario
):
    rec = Recorder(tmp_path, small_scenario(units="2"), can_log=False)
    path = tmp_path / "radio.json"
    rec.can_log.fill(RadioCounters.read(path, 2))  # the radio host died before writing it
    assert np.isnan(rec.can_log.energy_mJ).all()  # unknown energy, null in outcome.json
    RadioCounters(np.array([7, 9]), np.array([1.5, 2.5]), 9.5).write(path)
    rec.can_log.fill(RadioCounters.read(path, 2))
    assert rec.can_log.radio_tx.tolist() == [7, 9] and rec.can_log.energy_mJ.tolist() == [1.5, 2.5]
    rec.close()
    assert not (tmp_path / "can.blf").exists()  # sitl mode: the radio host writes the CAN log


def test_a_hub_that_died_unrecorded_reads_as_unknown_delivery(tmp_path: Path, small_scenario):
    scn = small_scenario(units="2")
    rec = Recorder(tmp_path, scn)
    rec.close()
    result = outcome(scn, rec, HubCounters.read(tmp_path / "hub.json", 2), 10.0, [0, 1])
    assert result["metrics"]["packet_delivery_ratio"] is None
    assert result["metrics"]["packets_delivered"] == 0


def test_fast_mode_polls_the_loops_the_processes_serve(tmp_path: Path, small_scenario):
    """The same loop classes as sitl mode's processes, over in-memory links and one step clock."""
    from swarmlink.adapters.can.bus import MemoryBus
    from swarmlink.adapters.mavlink.transport import MemoryTransport
    from swarmlink.parts.agent.loop import AgentLoop
    from swarmlink.parts.clock import FollowClock, StepClock
    from swarmlink.parts.hub.loop import HubLoop
    from swarmlink.parts.radio.loop import RadioLoop
    from swarmlink.parts.vehicle.loop import VehicleLoop
    from swarmlink.run.recording import StreamRecorder

    rec = Recorder(tmp_path, small_scenario(units="2"))
    swarm = FastSwarm(small_scenario(units="2"), rec)
    try:
        assert all(type(v) is VehicleLoop and isinstance(v.transport, MemoryTransport)
                   for v in swarm.vehicles)
        assert all(type(a) is AgentLoop and isinstance(a.clock, FollowClock)
                   and a.clock.base is swarm.clock for a in swarm.agents)
        assert type(swarm.hub) is HubLoop and isinstance(swarm.hub.bus, MemoryBus)
        assert type(swarm.radio) is RadioLoop and swarm.radio.clock is swarm.clock
        assert type(swarm.recorder) is StreamRecorder and isinstance(swarm.clock, StepClock)
    finally:
        swarm.close()
        rec.close()


def test_a_timed_fast_swarm_says_where_its_wall_time_went(tmp_path: Path, small_scenario):
    """bench/scale.py's breakdown: each part's loops, within the wall time of the steps."""
    scn = small_scenario(units="2")
    rec = Recorder(tmp_path, scn)
    swarm, plain = FastSwarm(scn, rec, timed=True), FastSwarm(scn, Recorder(tmp_path / "b", scn))
    try:
        assert plain.part_s is None
        t0 = time.perf_counter()
        for _ in range(30):
            swarm.step()
        wall = time.perf_counter() - t0
        assert swarm.part_s is not None and set(swarm.part_s) == {
            "vehicles", "recorder", "agents", "radio", "hub"}
        assert all(v > 0 for v in swarm.part_s.values()) and sum(swarm.part_s.values()) <= wall
    finally:
        for s in (swarm, plain):
            s.close()
        rec.close()


def test_the_vehicles_fly_the_scenarios_orbit_and_the_agents_inset_by_it(tmp_path: Path,
                                                                          scenario_text):
    """units.orbit_radius_m and final_glide are each vehicle's ORBIT_RADIUS_M and FINAL_GLIDE;
    each agent reads them back from its vehicle over the parameter protocol and keeps guard_m =
    orbit + 5 m ("auto", circling down)."""
    text = scenario_text(orbit_radius_m="20.0", final_glide="false")
    scn = scenario.loads(text, "orbit.toml").with_overrides(units=2)
    assert scn.controller.guard_m == 25.0
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec)
    try:
        while swarm.t_s < 2.0:
            swarm.step()
        ap = [v.node.glider.autopilot for v in swarm.vehicles]
        assert [(a.orbit_radius_m, a.final_glide) for a in ap] == [(20.0, False), (20.0, False)]
        assert [v.node.endpoint.params["ORBIT_RADIUS_M"] for v in swarm.vehicles] == [20.0, 20.0]
        assert all(not a.agent.endpoint.pending_params and a.agent.cfg.controller.guard_m == 25.0
                   for a in swarm.agents)  # asked, answered, and the estimate was right
    finally:
        swarm.close()
        rec.close()
