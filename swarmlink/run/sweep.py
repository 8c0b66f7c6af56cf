"""``swarmlink sweep``: one scenario over seeds and swept keys, each run a task on dask.distributed
(an embedded LocalCluster on 127.0.0.1, or a scheduler you give), collected into one table.

* The grid is every combination of the ``--set key=v1,v2`` values times every seed. A key is a
  dotted scenario key (``units.alt_m``, ``radio.packet_loss``); a value is a TOML scalar (``300``,
  ``0.5``, ``true``, ``"csma"`` or plain ``csma``). Every combination is read and preflighted
  before anything runs: a wrong key or value stops the sweep with the reader's message.
* Each run is a fast-mode run in ``DIR/runs/ID`` (its folder is published whole, so an outcome
  there means a finished run). Runs whose outcome exists are skipped: a sweep resumes.
* A run that fails is a row with ``status = error`` and the reason; the others go on. A run
  whose outcome lists problems (units lost or outside, separation, no stage switch, ...) is a
  row with ``status = problems`` and their kinds: it ran, but the swarm failed there.
* ``DIR/results.csv`` (and ``results.parquet`` with the ``parquet`` extra) has one row per run:
  the swept keys, the seed, ``status``, ``error``, ``problems``, ``run``, then every metric under
  ``outcome.json``'s names. ``DIR/summary.png`` shows each metric's distribution per swept value,
  over every run that was scored.
"""

from __future__ import annotations

import copy
import csv
import importlib.util
import itertools
import json
import math
import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from tqdm import tqdm

from swarmlink.errors import LinkLostError, ScenarioError
from swarmlink.run import run
from swarmlink.run.preflight import preflight
from swarmlink.scenario import Mode, Scenario, from_dict
from swarmlink.scenario.reader import default_text, parse_toml, read_text
from swarmlink.scenario.schema import DEFAULT_SOURCE

FIXED_COLUMNS = ("seed", "status", "error", "problems", "run")
#: how long a sweep waits for the scheduler it is given to answer (a live one answers in ms)
SCHEDULER_TIMEOUT_S = 10


@dataclass(frozen=True)
class Source:
    """The scenario as parsed TOML, with what resolves its relative paths."""

    data: dict[str, Any]
    source: str
    base_dir: str

    @classmethod
    def read(cls, file: Path | None) -> Source:
        if file is None:
            return cls(parse_toml(default_text(), DEFAULT_SOURCE), DEFAULT_SOURCE, str(Path.cwd()))
        return cls(parse_toml(read_text(file), str(file)), str(file),
                   str(Path(file).resolve().parent))

    def scenario(self, values: Sequence[tuple[str, Any]], seed: int) -> Scenario:
        data = copy.deepcopy(self.data)
        for key, value in values:
            set_key(data, key, value, self.source)
        return from_dict(data, self.source, Path(self.base_dir)).with_overrides(seed=seed)


def set_key(data: dict[str, Any], key: str, value: Any, source: str) -> None:
    """``data[a][b]... = value`` for ``key = "a.b..."``; a number indexes an array of tables
    (``areas.0.units``). The table must exist or be creatable; the reader judges the value."""
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        where = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"{source}: --set {key}: {where}: no such entry")
            node = node[int(part)]
        elif isinstance(node, dict):
            node = node.setdefault(part, {})
        if not isinstance(node, dict | list):
            raise ScenarioError(f"{source}: --set {key}: {where} is a value, not a table")
    if not isinstance(node, dict):
        raise ScenarioError(f"{source}: --set {key}: expected a key of a table")
    node[parts[-1]] = value


def parse_seeds(text: str) -> list[int]:
    """``1-100``, ``3``, ``1,4,7-9``: distinct seeds ≥ 0, in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ScenarioError(f"--seeds {text!r}: expected N, N-M or a comma list of them") from None
        if a < 0 or b < a:
            raise ScenarioError(f"--seeds {text!r}: {part!r} is not a range of seeds ≥ 0")
        seeds += [s for s in range(a, b + 1) if s not in seeds]
    return seeds


def parse_set(text: str) -> tuple[str, list[Any]]:
    """``key=v1,v2``: the key and its values, each read as a TOML scalar (else as a string)."""
    key, eq, values = text.partition("=")
    if not eq or not key.strip() or not values.strip():
        raise ScenarioError(f"--set {text!r}: expected KEY=V1,V2,... (e.g. units.alt_m=200,300)")
    out = []
    for v in values.split(","):
        v = v.strip()
        try:
            out.append(tomllib.loads(f"v = {v}")["v"])
        except tomllib.TOMLDecodeError:
            out.append(v)
    return key.strip(), out


@dataclass(frozen=True)
class Job:
    values: tuple[tuple[str, Any], ...]
    seed: int

    @property
    def run_id(self) -> str:
        keys = "_".join(f"{k.rsplit('.', 1)[-1]}={_name(v)}" for k, v in self.values)
        return f"{keys}_seed{self.seed}" if keys else f"seed{self.seed}"


def _name(v: Any) -> str:
    return "".join(c if c.isalnum() or c in ".-+" else "-" for c in str(v))


def plan(src: Source, seeds: Sequence[int], sets: Sequence[tuple[str, list[Any]]]) -> list[Job]:
    """Every run of the grid, each scenario read and preflighted now (a bad key stops it here)."""
    keys = [k for k, _ in sets]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"--set: a key given twice among {', '.join(keys)}")
    jobs = []
    for combo in itertools.product(*(vs for _, vs in sets)):
        values = tuple(zip(keys, combo, strict=True))
        scn = src.scenario(values, seeds[0] if seeds else 0)
        if scn.mode != Mode.FAST:
            raise ScenarioError(f"{src.source}: scenario.mode: a sweep runs fast mode (sitl runs "
                                "need the wall clock and the whole machine each); set it to fast")
        preflight(scn)
        jobs += [Job(values, seed) for seed in seeds]
    return jobs


def run_job(src: Source, job: Job, out_dir: str) -> dict[str, Any]:
    """One run (on a worker): its row of results.csv, ``status = error`` if it failed."""
    try:
        result = run(src.scenario(job.values, job.seed), Path(out_dir) / job.run_id,
                     progress=False, force=True)
    except Exception as err:  # the row says why; the other runs go on
        return {**_row(job), "status": "error", "error": f"{type(err).__name__}: {err}"}
    return scored_row(job, result)


def _row(job: Job) -> dict[str, Any]:
    return {**dict(job.values), "seed": job.seed, "status": "ok", "error": "", "problems": "",
            "run": job.run_id}


def scored_row(job: Job, result: dict[str, Any]) -> dict[str, Any]:
    """The row of a run that was scored: ``status = problems`` and their kinds with counts
    (``landed_outside:3;time_limit:1``) where its outcome lists any, an empty list being the
    only success."""
    found = ";".join(f"{p['problem']}:{p['count']}" for p in result["problems"])
    return {**_row(job), "status": "problems" if found else "ok", "problems": found,
            **result["metrics"]}


def _finished(job: Job, out: Path) -> dict[str, Any] | None:
    """The row of a run already in ``out/runs``, None if it has no readable outcome."""
    try:
        result = json.loads((out / "runs" / job.run_id / "outcome.json").read_text())
        return scored_row(job, result)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def lost_row(job: Job, out: Path, err: BaseException) -> dict[str, Any]:
    """The row of a run whose result never came back: its outcome if the worker published one
    before the link went (the row then agrees with what a rerun would skip), else an error."""
    return _finished(job, out) or {**_row(job), "status": "error",
                                   "error": f"{type(err).__name__}: {err}"}


@dataclass
class SweepResult:
    rows: list[dict[str, Any]]
    keys: list[str]
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    with_problems: int = 0
    files: list[Path] = field(default_factory=list)


def sweep(file: Path | None, seeds: Sequence[int], sets: Sequence[tuple[str, list[Any]]],
          out: Path, workers: int | None = None, scheduler: str | None = None,
          progress: bool = True) -> SweepResult:
    """Run the grid on dask (``scheduler`` an address, else a LocalCluster of ``workers``)."""
    src = Source.read(file)
    jobs = plan(src, seeds, sets)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for job in jobs:
        done = _finished(job, out)
        if done is None:
            todo.append(job)
        else:
            rows[job.run_id] = done
    res = SweepResult([], [k for k, _ in sets], skipped=len(jobs) - len(todo))
    if todo:
        _dispatch(src, todo, out, workers, scheduler, progress, rows, res)
    res.rows = [rows[j.run_id] for j in jobs if j.run_id in rows]
    res.failed = sum(r["status"] == "error" for r in res.rows)
    res.with_problems = sum(r["status"] == "problems" for r in res.rows)
    res.files = write_results(out, res.rows, res.keys)
    return res


def _dispatch(src: Source, todo: list[Job], out: Path, workers: int | None,
              scheduler: str | None, progress: bool, rows: dict[str, dict[str, Any]],
              res: SweepResult) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as err:
            raise LinkLostError(f"--scheduler {scheduler}: no dask scheduler answered there "
                                f"within {SCHEDULER_TIMEOUT_S} s ({type(err).__name__}: {err}); "
                                "nothing ran") from err
    else:
        n = workers or max(1, min(len(todo), os.cpu_count() or 1))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        futures = {client.submit(run_job, src, job, str(out / "runs"), pure=False): job
                   for job in todo}
        bar = tqdm(total=len(todo), unit="run", disable=not progress)
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                row = fut.result()
            except Exception as err:  # the worker or the scheduler died (KilledWorker, ...)
                row = lost_row(job, out, err)
            rows[job.run_id] = row
            res.ran += 1
            bar.update(1)
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def write_results(out: Path, rows: list[dict[str, Any]], keys: list[str]) -> list[Path]:
    """results.csv (and .parquet with pandas and pyarrow) and summary.png."""
    metrics: list[str] = []
    for r in rows:
        metrics += [k for k in r if k not in keys and k not in FIXED_COLUMNS and k not in metrics]
    columns = [*keys, *FIXED_COLUMNS, *metrics]
    path = out / "results.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, columns, restval="")
        w.writeheader()
        w.writerows(rows)
    files = [path]
    if all(importlib.util.find_spec(m) is not None for m in ("pandas", "pyarrow")):
        import pandas as pd

        pd.read_csv(path).to_parquet(out / "results.parquet")
        files.append(out / "results.parquet")
    files.append(summary_png(out / "summary.png", rows, keys, metrics))
    return files


def summary_png(path: Path, rows: list[dict[str, Any]], keys: list[str],
                metrics: list[str]) -> Path:
    """Each numeric metric's values over the seeds, one box per combination of swept values,
    over every scored run: those with problems too, or a sweep would hide where the swarm failed."""
    scored = [r for r in rows if r["status"] != "error"]
    bad = sum(r["status"] == "problems" for r in scored)

    def is_number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool)

    numeric = [m for m in metrics
               if any(is_number(r.get(m)) for r in scored)
               and all(is_number(r.get(m)) or r.get(m) is None for r in scored)]
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in scored:
        groups.setdefault(", ".join(f"{k.rsplit('.', 1)[-1]}={r[k]}" for k in keys) or "all", []
                          ).append(r)
    cols = 3
    nrows = max(1, math.ceil(len(numeric) / cols))
    fig = Figure(figsize=(4 * cols, 2.6 * nrows + 0.6), layout="constrained")
    fig.suptitle(f"{len(scored)} runs of {len(rows)} scored, {bad} of them with problems; each box: "
                 "the seeds of one setting")
    for i, m in enumerate(numeric):
        ax = fig.add_subplot(nrows, cols, i + 1)
        data = [[r[m] for r in g if r.get(m) is not None] for g in groups.values()]
        ax.boxplot(data, tick_labels=list(groups), showmeans=True)
        ax.set_title(m, fontsize=9)
        ax.tick_params(axis="x", labelsize=7, rotation=30)
        ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=90)
    return path
