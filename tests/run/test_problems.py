"""The outcome says what went wrong: every unit counts in inside_fraction (a lost one is not
inside), a touchdown in an obstacle is not inside, and ``problems`` lists each failure with its
count and units; an empty list is the only success."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmlink import scenario
from swarmlink.adapters.contracts import HubCounters, SetpointKind, TickRecord
from swarmlink.run.fast import run_fast
from swarmlink.run.outputs import summary
from swarmlink.run.recording import Recorder
from swarmlink.run.scoring import air_separation, outcome

DEFAULT = (Path(scenario.__file__).parent.parent / "data" / "default_scenario.toml").read_text()
#: 4 units, an obstacle of 60 m radius (Appendix I, a = 4, c = 0: r = 3d) at the centre
WITH_OBSTACLE = DEFAULT.replace("units = 12", "units = 4").replace(
    "obstacles = []", "[[obstacles]]\nshape = { a = 4, c = 0, d = 20 }\ncenter_m = [0, 0]")


def _landed(scn: scenario.Scenario, tmp_path: Path, where: dict[int, complex],
            t_s: float = 200.0) -> Recorder:
    """A recorder whose units touched down at ``where`` (unit index -> local x + iy), as a
    vehicle's touchdown STATUSTEXT would have it recorded."""
    rec = Recorder(tmp_path, scn)
    for k, z in where.items():
        lat, lon, _ = scn.origin.to_geodetic(z.real, z.imag, 0.0)
        rec.watch[k].touchdown = (float(lat), float(lon))
        rec.watch[k].touchdown_t_s = t_s
    rec.close()
    return rec


def _kinds(result: dict) -> dict[str, list[int]]:
    return {p["problem"]: p["units"] for p in result["problems"]}


def test_a_clean_landing_has_no_problems(tmp_path):
    scn = scenario.loads(DEFAULT.replace("units = 12", "units = 3"), "clean.toml")
    rec = _landed(scn, tmp_path, {0: -100 + 0j, 1: 0j, 2: 100 + 0j})
    result = outcome(scn, rec, None, 200.0, [])
    kinds = _kinds(result)
    assert "network_unknown" in kinds  # no hub counters were given: said, not hidden
    assert set(kinds) - {"network_unknown", "no_stage_switch"} == set()
    assert result["metrics"]["inside_fraction"] == 1.0


def test_a_touchdown_in_an_obstacle_is_not_inside_and_is_a_problem(tmp_path):
    scn = scenario.loads(WITH_OBSTACLE, "obstacle.toml")
    rec = _landed(scn, tmp_path, {0: 15 + 0j, 1: -150 + 0j, 2: 150 + 0j, 3: 0 + 150j})
    result = outcome(scn, rec, None, 200.0, [])
    u = result["units"]
    assert u[0]["in_obstacle"] and not u[0]["inside"]
    assert [x["inside"] for x in u[1:]] == [True, True, True]
    assert result["metrics"]["inside_fraction"] == 0.75
    assert _kinds(result)["landed_in_obstacle"] == [1]


def test_lost_units_count_as_not_inside_and_the_time_limit_is_named(tmp_path):
    scn = scenario.loads(DEFAULT.replace("units = 12", "units = 4"), "lost.toml")
    rec = _landed(scn, tmp_path, {0: -100 + 0j, 1: 100 + 0j, 2: 5000 + 0j})  # unit 4 never landed
    result = outcome(scn, rec, None, scn.time_limit_s, [3])
    assert result["metrics"]["inside_fraction"] == 0.5  # 2 of 4, not 2 of the 3 that landed
    kinds = _kinds(result)
    assert kinds["units_lost"] == [4] and kinds["time_limit"] == [4]
    assert kinds["landed_outside"] == [3]
    text = summary(scn, result, tmp_path, "fast")
    assert "PROBLEM: 1 of 4 units lost" in text and "PROBLEM: 1 units landed outside" in text
    assert "time limit (900 s) ended the run with 1 units in the air" in text


def test_touchdowns_closer_than_d0_are_a_problem(tmp_path):
    scn = scenario.loads(DEFAULT.replace("units = 12", "units = 3"), "close.toml")
    rec = _landed(scn, tmp_path, {0: 0j, 1: 4 + 0j, 2: 100 + 0j})  # d_0 = 10 m
    result = outcome(scn, rec, None, 200.0, [])
    assert _kinds(result)["separation_below_d0"] == [1, 2]
    assert result["metrics"]["min_separation_m"] < scn.controller.d_0_m
    assert np.isfinite(result["metrics"]["min_separation_m"])


def _track(rec: Recorder, k: int, t_s: float, z: complex, alt_m: float) -> None:
    rec.tracks.append((k, TickRecord(t_s, z, alt_m, 0j, z, 0j, 2, SetpointKind.POSITION, 1, 1)))


def test_air_separation_is_the_closest_approach_of_two_gliders_in_the_air(tmp_path):
    scn = scenario.loads(DEFAULT.replace("units = 12", "units = 3"), "air.toml")
    rec = _landed(scn, tmp_path, {0: -100 + 0j, 1: 100 + 0j, 2: 0 + 100j}, t_s=50.0)
    for step in range(400):  # 10 Hz for 40 s: units 1 and 2 cross 3 m apart in height at t = 20 s
        t = step / 10.0
        _track(rec, 0, t, complex(-200 + 10 * t, 0), 100.0)
        _track(rec, 1, t, complex(200 - 10 * t, 0), 103.0)
        _track(rec, 2, t, 0 + 300j, 100.0)  # far from both
    _track(rec, 0, 60.0, 0j, 0.0)  # after its touchdown at 50 s: on the ground, not counted
    _track(rec, 1, 60.0, 0j, 0.0)
    closest, conflicts = air_separation(scn, rec)
    assert closest == pytest.approx(3.0)
    assert [(c["units"], c["closest_t_s"], c["closest_m"]) for c in conflicts] == [([1, 2], 20.0, 3.0)]
    assert conflicts[0]["first_t_s"] == pytest.approx(19.6)  # 9.0 m apart: inside d_0 = 10 m
    result = outcome(scn, rec, None, 60.0, [])
    assert result["metrics"]["min_air_separation_m"] == 3.0 and result["metrics"]["air_conflicts"] == 1
    assert _kinds(result)["air_conflicts"] == [1, 2]


@pytest.mark.slow
def test_automatic_weights_keep_every_touchdown_d0_out_of_an_obstacle(tmp_path):
    """The default field with a 50 m-radius obstacle at its centre, weights "auto": with k_O = 0
    (as before) unit 7 landed 25 m from the centre, inside it, and the score said 1.0."""
    text = DEFAULT.replace("obstacles = []", "[[obstacles]]\nshape = { a = 4, c = 0, d = 16.667 }"
                           "\ncenter_m = [0, 0]")
    result = run_fast(scenario.loads(text, "obstacle.toml"), tmp_path, progress=False, workers=2)
    d0 = 10.0
    nearest = min(abs(complex(u["touchdown"]["x_m"], u["touchdown"]["y_m"])) for u in result["units"])
    assert nearest >= 50.0 + d0, nearest  # measured 75.8 m
    assert result["metrics"]["inside_fraction"] == 1.0
    assert "landed_in_obstacle" not in _kinds(result)
    # without emptying its surroundings: as close to the Lloyd placement as the plain field's 1.03
    assert result["metrics"]["cvt_ratio"] <= 1.1, result["metrics"]["cvt_ratio"]


def _heard(rec: Recorder, k: int, t_s: float, heard: int, alt_m: float = 100.0,
           switched_by: str = "") -> None:
    z = complex(100 * k, 0)  # units 100 m apart: no conflict in the air
    rec.tracks.append((k, TickRecord(t_s, z, alt_m, 0j, z, 0j, 1 + bool(switched_by),
                                     SetpointKind.POSITION, heard, heard, switched_by)))


def test_network_loss_is_an_event_and_a_warning_not_a_problem(tmp_path):
    """A swarm that lost its network and still landed inside and apart did not fail: the outcome
    lists the events with their times and the summary warns (README: "problems")."""
    scn = scenario.loads(DEFAULT.replace("units = 12", "units = 3"), "net.toml")
    rec = _landed(scn, tmp_path, {0: -100 + 0j, 1: 0j, 2: 100 + 0j}, t_s=100.0)
    for step in range(900):
        t = step / 10.0
        _heard(rec, 0, t, 2 if t < 40.0 or t >= 60.0 else 0, switched_by="evidence" * (t >= 30))
        _heard(rec, 1, t, 2 if t < 40.0 else 0)  # never heard it again
        _heard(rec, 2, t, 0)  # never heard anyone: alone from the start, nothing lost
    _heard(rec, 1, 120.0, 0, alt_m=0.0)  # after its touchdown: not counted
    result = outcome(scn, rec, HubCounters(np.ones((3, 3), int), np.zeros((3, 3), int)), 130.0, [],
                     events=[{"t_s": 50.0, "process": "hub", "event": "died", "exit_code": -9},
                             {"t_s": 70.0, "process": "sitl-3", "event": "killed"}])
    net = [(e["t_s"], e["unit"], e["event"]) for e in result["events"]]
    assert net == [(40.0, 1, "network_lost"), (40.0, 2, "network_lost"), (50.0, None, "died"),
                   (60.0, 1, "network_restored"), (70.0, 3, "killed")]
    assert "network_lost" not in {p["problem"] for p in result["problems"]}
    assert result["problems"] == [] and result["metrics"]["inside_fraction"] == 1.0
    assert result["units"][0]["stage_switch"] == {"t_s": 30.0, "by": "evidence"}
    assert result["units"][1]["stage_switch"] is None
    text = summary(scn, result, tmp_path, "fast")
    assert ("WARNING: the swarm network was lost by 2 of 3 units, the first at t = 40.0 s; 1 heard "
            "it again") in text and "problems: none" in text
