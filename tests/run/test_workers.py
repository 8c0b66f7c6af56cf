"""fast mode with worker processes (``swarmlink run --workers N``): the same outputs byte for byte
as one process (also where an agent ticks in the run's process and its vehicle flies in a
worker), a unit killed in a worker as in one process, a worker killed and its units lost."""

import logging
import os
import signal
from pathlib import Path

import pytest

from swarmlink.cli import main
from swarmlink.run import fast
from swarmlink.run.fast import FastSwarm, run_fast
from swarmlink.run.recording import Recorder
from swarmlink.run.scoring import lost_units, outcome
from swarmlink.run.units import (
    WORKER_AGENT_COST,
    ServedUnits,
    Span,
    agent_share,
    serve_units,
    spans,
    step_units,
    vehicle_address,
)

OUTPUTS = ("flight.tlog", "can.blf", "tracks.csv", "outcome.json")
#: 5 units over 2 processes, units 2 and 3 crossing: their agents tick in the run's process, their
#: vehicles fly in the worker (as a 100-unit run splits them)
CROSSING = [Span(range(0, 1), range(0, 3)), Span(range(1, 5), range(3, 5))]


@pytest.mark.parametrize(("n", "workers"), [(n, w) for n in (1, 2, 3, 5, 12, 34, 100)
                                             for w in (1, 2, 3, 4) if w <= n])
def test_the_spans_cover_every_unit_once_in_order_and_the_own_is_the_smaller(n, workers):
    got = spans(n, workers)
    assert len(got) == workers and all(len(s.agents) > 0 for s in got)
    assert [k for s in got for k in s.agents] == list(range(n))
    assert [k for s in got for k in s.vehicles] == list(range(n))
    # a vehicle flies where its agent ticks, or in the first worker for an agent of the run's
    assert all(set(s.agents) <= set(s.vehicles) for s in got[1:])
    assert set(got[0].vehicles) <= set(got[0].agents)
    assert all(k in got[1].vehicles for k in got[0].agents if k not in got[0].vehicles)
    if workers > 1:
        assert len(got[0].vehicles) <= min(len(s.vehicles) for s in got[1:])


def test_the_default_on_two_processes_overlaps_the_runs_serving_with_the_workers_flight():
    """At 12 units one span each (4 of 12 in the run) kept the run waiting for the worker's
    flight and agents; the split the step model picks has the run tick more agents than it
    flies vehicles, and the model puts it below every split that gives the run one span."""
    own, _ = spans(12, 2)
    assert len(own.vehicles) < len(own.agents)
    chosen = step_units(12, len(own.vehicles), len(own.agents), 1)
    assert all(chosen < step_units(12, k, k, 1) for k in range(1, 7))


def test_the_step_model_waits_for_the_slowest_worker_and_the_serving():
    """A worker's agents wait for the step to begin (the serving), the run's for every flight."""
    a, s = agent_share(12), serve_units(12)
    v = 1.0 - a
    # 12 units on 3: the run flies 2 and ticks 4; worker 1 flies 4 (its 2 and the run's 2 more)
    # and ticks 4, worker 2 flies and ticks 4
    flight = 6 * v
    run = max(s + 2 * v, flight) + 4 * a
    worker = max(flight, s) + 4 * a * WORKER_AGENT_COST
    assert step_units(12, 2, 4, 2) == pytest.approx(max(run, worker))


def test_workers_outside_one_to_the_units_are_refused(tmp_path: Path, small_scenario):
    scn = small_scenario(units="2")
    for workers in (0, 3):
        with pytest.raises(ValueError, match=f"workers must be 1 to the number of units \\(2\\), "
                                             f"got {workers}"):
            FastSwarm(scn, Recorder(tmp_path, scn), workers=workers)


def test_the_cli_says_where_workers_do_not_apply(capsys):
    assert main(["run", "--mode", "sitl", "--workers", "2", "--quiet"]) == 2
    assert "--workers is fast mode's" in capsys.readouterr().err
    assert main(["run", "--workers", "13", "--quiet"]) == 2
    assert "--workers 13: give 1 to the number of units (12)" in capsys.readouterr().err


def test_a_hundred_units_split_with_agents_in_the_run_and_their_vehicles_in_a_worker():
    own, worker = spans(100, 2)
    assert len(own.vehicles) < len(own.agents) and own.agents.stop in worker.agents
    assert set(own.agents) - set(own.vehicles) <= set(worker.vehicles)


def test_an_agent_in_the_run_and_its_vehicle_in_a_worker_write_what_one_process_writes(
    tmp_path: Path, small_scenario, monkeypatch: pytest.MonkeyPatch
):
    """The tlog, CAN log, tracks and outcome of 45 sim s: one process's, with units 2-5's vehicles
    in a worker and the agents of units 2-3 in the run (three processes, one unit each:
    tests/run/test_run.py's byte identity)."""
    scn = small_scenario(units="5", time_limit_s="45.0")
    run_fast(scn, tmp_path / "one", progress=False)
    monkeypatch.setattr(fast, "spans", lambda n, workers: CROSSING)
    run_fast(scn, tmp_path / "two", progress=False, workers=2)
    for name in OUTPUTS:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes(), name


def _killed_at(scn, out: Path, workers: int, unit: int, t_kill_s: float, t_end_s: float):
    rec = Recorder(out, scn)
    swarm = FastSwarm(scn, rec, workers=workers)
    while swarm.t_s < t_kill_s:
        swarm.step()
    swarm.kill(unit)  # after its worker flew the next step ahead: that flight must not count
    while swarm.t_s < t_end_s:
        swarm.step()
    swarm.close()
    rec.close()
    return swarm, rec


@pytest.mark.parametrize("unit", [2, 4])
def test_a_vehicle_killed_in_a_worker_stops_as_in_one_process(
    tmp_path: Path, small_scenario, monkeypatch: pytest.MonkeyPatch, unit: int
):
    """Unit 3's agent ticks in the run's process, unit 5's in the worker; each one's vehicle flies
    in the worker and had flown the next step when it was killed."""
    scn = small_scenario(units="5")
    one, rec_one = _killed_at(scn, tmp_path / "one", 1, unit, 20.0, 30.0)
    monkeypatch.setattr(fast, "spans", lambda n, workers: CROSSING)
    two, rec_two = _killed_at(scn, tmp_path / "two", 2, unit, 20.0, 30.0)
    assert unit in two.dead and unit in two.workers[0].span.vehicles
    assert (tmp_path / "one" / "flight.tlog").read_bytes() == (
        tmp_path / "two" / "flight.tlog").read_bytes()
    assert rec_one.tracks == rec_two.tracks
    last = rec_two.watch[unit].position
    assert last is not None and 19000 <= last.time_boot_ms <= 20000  # silent since the kill
    assert one.rejections() == two.rejections()


def test_a_killed_worker_loses_its_units_and_the_run_says_so(
    tmp_path: Path, small_scenario, caplog: pytest.LogCaptureFixture
):
    scn = small_scenario(units="3")
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec, workers=2)
    (worker,) = swarm.workers
    assert worker.units == [1, 2]
    while swarm.t_s < 10.0:
        swarm.step()
    os.kill(worker.proc.pid, signal.SIGKILL)
    with caplog.at_level(logging.ERROR, logger="swarmlink.run.fast"):
        duration = swarm.run()  # unit 1 flies on and lands: the run ends there
    swarm.close()
    rec.close()
    assert duration < scn.time_limit_s
    assert swarm.dead == set(worker.units) == {1, 2}
    assert any(f"the worker of units 2-3 (pid {worker.proc.pid}) stopped" in r.message
               and "its units are lost" in r.message for r in caplog.records)
    result = outcome(scn, rec, swarm.hub.counters(), duration, lost_units(rec, swarm.dead))
    assert [u["lost"] for u in result["units"]] == [False, True, True]
    assert result["units"][0]["inside"]
    assert ("units_lost", [2, 3]) in [(p["problem"], p["units"]) for p in result["problems"]]


def test_a_flight_ahead_the_run_never_stepped_into_counts_for_nothing(small_scenario):
    """A worker flies its vehicles a step ahead; if the run stops first, or kills a vehicle, that
    flight never happened: what the vehicles refused in it is not counted (in this process, the
    worker's side of the pipe on its own)."""
    served = ServedUnits(small_scenario(units="2"), Span(range(2), range(2)))
    try:
        served.tick([], [])  # t = 0
        before = served.rejections()[0]
        served.hub.send(b"\xfd\x09garbled", vehicle_address(1))  # waits for unit 2's vehicle
        served.fly(0.1, [])
        assert served.group.rejections()[0][1] != before[1]  # the flight refused it ...
        assert served.rejections()[0] == before  # ... and the answer does not count it yet
        served.tick([], [1])  # unit 2 killed before the step: its flight never happened
        assert served.rejections()[0][1] == before[1]
        served.hub.send(b"\xfd\x09garbled", vehicle_address(0))
        served.fly(0.2, [])
        served.tick([], [])  # stepped into: unit 1's refusal counts from here
        assert served.rejections()[0][0] != before[0]
    finally:
        served.close()


def test_a_run_stopped_between_a_tick_and_its_answer_closes_with_the_workers_counts(
    tmp_path: Path, small_scenario
):
    """Ctrl-C can land while the run waits for a worker's tick: that answer is still in the pipe
    when the run closes, ahead of the worker's refusals."""
    scn = small_scenario(units="2")
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec, workers=2)
    for _ in range(5):
        swarm.step()
    (worker,) = swarm.workers
    worker.tick()  # asked, never answered: as if interrupted there
    swarm.close()
    rec.close()
    counts = swarm.rejections()
    assert set(counts) == {"sitl", "agent"} and all(v == 0 for v in counts["sitl"].values())
    assert not worker.proc.is_alive() and worker.proc.exitcode == 0
