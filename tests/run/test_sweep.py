"""``swarmlink sweep`` on dask.distributed: an embedded LocalCluster, and a real ``dask scheduler``
and ``dask worker`` on 127.0.0.1; one row per run, a rerun skips what is done, a bad key stops the
sweep before anything runs, a run whose swarm failed is a row that says so."""

from __future__ import annotations

import contextlib
import csv
import json
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarmlink.cli import main
from swarmlink.errors import ScenarioError
from swarmlink.run import sweep as sweep_module
from swarmlink.run.sweep import Source, lost_row, parse_seeds, parse_set, plan, run_job, sweep


@pytest.fixture
def tiny(tmp_path: Path, scenario_text) -> Path:
    """Two gliders released 40 m up beside the area: a run of about 3 s."""
    f = tmp_path / "tiny.toml"
    f.write_text(scenario_text(units="2", units__alt_m="40.0", freeze_alt_m="10.0",
                               release_center_m="[-150.0, 0.0]", time_limit_s="200.0"))
    return f


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_seeds_and_sets_parse_as_a_user_writes_them() -> None:
    assert parse_seeds("1-3,7,2") == [1, 2, 3, 7]
    assert parse_set("units.alt_m=200,300.5") == ("units.alt_m", [200, 300.5])
    assert parse_set('radio.mac=csma,"cdma"') == ("radio.mac", ["csma", "cdma"])
    for bad in ("3-1", "x", "-2"):
        with pytest.raises(ScenarioError, match="--seeds"):
            parse_seeds(bad)
    with pytest.raises(ScenarioError, match="expected KEY=V1,V2"):
        parse_set("units.alt_m")


def test_a_sweep_on_the_embedded_cluster_has_one_row_per_run_and_resumes(tiny, tmp_path) -> None:
    out = tmp_path / "sweep"
    res = sweep(tiny, [1], [parse_set("units.alt_m=40,60")], out, workers=2, progress=False)
    assert (res.ran, res.skipped, res.failed) == (2, 0, 0)
    rows = _rows(out / "results.csv")
    assert [(r["units.alt_m"], r["seed"]) for r in rows] == [("40", "1"), ("60", "1")]
    assert all(r["status"] == "ok" and r["problems"] == "" and float(r["inside_fraction"]) == 1.0
               for r in rows)
    # every metric under outcome.json's names, as that run's outcome has it
    first = json.loads((out / "runs" / rows[0]["run"] / "outcome.json").read_text())
    assert set(first["metrics"]) <= set(rows[0]) and rows[0]["hex_ratio"] == str(
        first["metrics"]["hex_ratio"])
    assert first["scenario"]["units"]["alt_m"] == 40.0 and first["scenario"]["seed"] == 1
    assert (out / "summary.png").stat().st_size > 10_000 and (out / "results.parquet").exists()
    stamp = (out / "runs" / rows[0]["run"] / "outcome.json").stat().st_mtime_ns
    again = sweep(tiny, [1, 2], [parse_set("units.alt_m=40,60")], out, workers=2,
                  progress=False)
    assert (again.ran, again.skipped) == (2, 2) and len(_rows(out / "results.csv")) == 4
    assert (out / "runs" / rows[0]["run"] / "outcome.json").stat().st_mtime_ns == stamp


def test_a_run_whose_swarm_failed_is_a_row_with_its_problems_and_the_summary_counts_it(
        tiny, tmp_path, capsys) -> None:
    """A 10 s time limit ends the run with both gliders in the air: it ran, but the swarm failed,
    and neither the row nor the summary may read as a success (resumed, the same)."""
    args = ["sweep", str(tiny), "--set", "scenario.time_limit_s=10,200", "--out",
            str(tmp_path / "s"), "--workers", "2", "--quiet"]
    for again in (False, True):
        assert main(args) == 0  # scored runs, as `swarmlink run` exits 0 on a failed swarm
        said = capsys.readouterr().out
        now = "0 run now, 2 already there" if again else "2 run now, 0 already there"
        assert f"2 runs ({now}, 0 failed, 1 with problems)" in said
        assert "PROBLEMS time_limit_s=10_seed1: units_lost:2;time_limit:2" in said
        short, full = _rows(tmp_path / "s" / "results.csv")
        assert (short["status"], short["problems"], short["inside_fraction"]) == (
            "problems", "units_lost:2;time_limit:2", "0.0")
        assert (full["status"], full["problems"]) == ("ok", "")


def test_a_wrong_key_stops_the_sweep_before_anything_runs(tiny, tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "swarmlink", "sweep", str(tiny), "--set",
                        "units.alt_mm=40,60", "--out", str(tmp_path / "s"), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "units.alt_mm: unknown key; did you mean 'alt_m'?" in r.stderr
    assert not (tmp_path / "s").exists()
    r = subprocess.run([sys.executable, "-m", "swarmlink", "sweep", str(tiny), "--set",
                        "units.units=40", "--out", str(tmp_path / "s"), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "units.units" in r.stderr


def test_no_scheduler_at_the_address_is_a_clear_error_that_keeps_what_was_there(
        tiny, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(sweep_module, "SCHEDULER_TIMEOUT_S", 2)
    out = tmp_path / "s"
    out.mkdir()
    (out / "results.csv").write_text("seed,status\n1,ok\n")
    assert main(["sweep", str(tiny), "--scheduler", "tcp://127.0.0.1:9", "--out", str(out),
                 "--quiet"]) == 2
    said = capsys.readouterr().err
    assert ("--scheduler tcp://127.0.0.1:9: no dask scheduler answered there within 2 s" in said
            and "nothing ran" in said)
    assert (out / "results.csv").read_text() == "seed,status\n1,ok\n"


def test_a_run_whose_result_was_lost_on_the_way_is_its_outcome_if_one_was_published(
        tiny, tmp_path) -> None:
    """The worker published seed 1 and the link went before its result came back: the row is
    the scored run a rerun would skip; seed 2 never finished and is the error."""
    src = Source.read(tiny)
    published, unfinished = plan(src, [1, 2], [])
    ran = run_job(src, published, str(tmp_path / "runs"))
    lost = OSError("Timed out trying to connect to the scheduler")
    assert ran["status"] == "ok" and lost_row(published, tmp_path, lost) == ran
    assert lost_row(unfinished, tmp_path, lost) == {
        "seed": 2, "status": "error", "error": "OSError: Timed out trying to connect to the "
        "scheduler", "problems": "", "run": "seed2"}


@contextlib.contextmanager
def dask_cluster() -> Iterator[tuple[str, subprocess.Popen]]:
    """``dask scheduler`` and one ``dask worker`` as a user starts them for a cluster, on
    127.0.0.1: (the scheduler's address, its process); both stopped on the way out."""
    bin_dir = Path(sys.executable).parent
    sched = subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1",
                              "--port", "0", "--no-dashboard"], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    worker = None
    try:
        address, seen = None, []
        end = time.monotonic() + 60
        while address is None and time.monotonic() < end:
            line = sched.stdout.readline()
            seen.append(line)
            m = re.search(r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)", line)
            address = m.group(1) if m else None
        assert address, "".join(seen)
        worker = subprocess.Popen([str(bin_dir / "dask"), "worker", address, "--nworkers", "1",
                                   "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        yield address, sched
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        if sched.stdout is not None:
            sched.stdout.close()


@pytest.mark.slow
def test_a_sweep_on_a_real_dask_scheduler_and_worker(tiny, tmp_path) -> None:
    """The sweep connects with --scheduler and the worker runs every run."""
    with dask_cluster() as (address, _):
        r = subprocess.run([sys.executable, "-m", "swarmlink", "sweep", str(tiny), "--seeds",
                            "1-2", "--scheduler", address, "--out", str(tmp_path / "s"),
                            "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "2 runs (2 run now, 0 already there, 0 failed, 0 with problems)" in r.stdout
    assert [row["seed"] for row in _rows(tmp_path / "s" / "results.csv")] == ["1", "2"]


@pytest.mark.slow
def test_a_scheduler_killed_mid_sweep_ends_it_with_every_row_saying_what_became_of_it(
        tiny, tmp_path) -> None:
    """The scheduler dies once the first run is published, before or after its result reached
    the sweep: the sweep ends at once (exit 1), results.csv has a row for each run, ok for the
    published one, an error naming the lost scheduler for the others."""
    out = tmp_path / "s"
    with dask_cluster() as (address, sched):
        sweeping = subprocess.Popen([sys.executable, "-m", "swarmlink", "sweep", str(tiny),
                                     "--seeds", "1-6", "--scheduler", address, "--out", str(out),
                                     "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True)
        end = time.monotonic() + 120
        while not (out / "runs" / "seed1" / "outcome.json").exists():  # published, not staged
            assert time.monotonic() < end and sweeping.poll() is None
            time.sleep(0.1)
        sched.kill()
        said, _ = sweeping.communicate(timeout=120)
    assert sweeping.returncode == 1
    rows = {r["run"]: r for r in _rows(out / "results.csv")}
    assert sorted(rows) == [f"seed{k}" for k in range(1, 7)] and rows["seed1"]["status"] == "ok"
    lost = [r for r in rows.values() if r["status"] == "error"]
    assert lost and all("scheduler" in r["error"] for r in lost)
    assert f"6 runs (6 run now, 0 already there, {len(lost)} failed, 0 with problems)" in said
