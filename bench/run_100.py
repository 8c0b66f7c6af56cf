"""A whole 100-unit fast run against the whole default 12-unit run (not a test: minutes).

    python bench/run_100.py [--scenario bench/swarm_100_local.toml] [--seed 1] [--workers 2]

Each run is ``swarmlink run FILE --mode fast --workers N --quiet`` in a process of its own,
outputs written, as a user runs it (both with the same ``--workers``, default 2: this machine's
two cores; 1 for one process): first the default scenario (the baseline, in this same run), then the 100-unit
one (default: ``swarm_100_local.toml`` beside this script, the default's laws and radio over a
1.2 km² area with a 300 m range). Printed for each: the wall time, the cost per unit and simulated
second, and the outcome's verdicts (a fast run that flew badly is no result); then the 100-unit
run's wall against the 5 min target and its cost per unit against the default's (target ≤ 1.5).
Beside each wall, the CPU time the VM's host took from this machine's cores meanwhile (Linux's
steal time, /proc/stat): one cause of a slow hour on a shared VM; a host that runs the cores
slower shows nothing there.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
WALL_TARGET_S = 300.0
PER_UNIT_TARGET = 1.5


def steal_s() -> float | None:
    """CPU seconds the hypervisor has run others on this machine's cores since boot (the steal
    column of /proc/stat's cpu line), or None where there is no /proc/stat."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    except OSError:
        return None
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else None


def fly(scenario: str | None, seed: int, out: Path, workers: int) -> tuple[float, dict]:
    """(wall s, outcome) of one fast run; ``scenario`` None is the embedded default."""
    cmd = [sys.executable, "-m", "swarmlink", "run", *([scenario] if scenario else []),
           "--mode", "fast", "--seed", str(seed), "--workers", str(workers), "--out", str(out),
           "--force", "--quiet"]
    stolen0, t0 = steal_s(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall, stolen1 = time.perf_counter() - t0, steal_s()
    if stolen0 is not None and stolen1 is not None:
        print(f"  (the host took {stolen1 - stolen0:.0f} s of the cores' time during these "
              f"{wall:.0f} s: {(stolen1 - stolen0) / wall:.0%} of one core)", flush=True)
    return wall, json.loads((out / "outcome.json").read_text())


def report(label: str, wall_s: float, result: dict) -> float:
    m = result["metrics"]
    n, sim_s = m["units_deployed"] + m["units_lost"], m["duration_s"]
    per_ms = wall_s / (n * sim_s) * 1e3
    problems = ",".join(p["problem"] for p in result["problems"]) or "none"
    print(f"{label}: {n} units, {sim_s:.0f} sim s in {wall_s:.0f} s wall -> {per_ms:.2f} ms per "
          f"unit and sim s; inside {m['inside_fraction']:.3f}, min separation "
          f"{m['min_separation_m']:.1f} m, in the air {m['min_air_separation_m']:.1f} m, hex "
          f"{m['hex_ratio']:.3f}, cvt {m['cvt_ratio']:.3f}; problems: {problems}", flush=True)
    return per_ms


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=str(HERE / "swarm_100_local.toml"))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--workers", type=int, default=2, help="swarmlink run --workers (default 2)")
    args = p.parse_args()
    print(f"--workers {args.workers}", flush=True)
    with tempfile.TemporaryDirectory() as d:
        base = report("default", *fly(None, args.seed, Path(d) / "default", args.workers))
        wall, result = fly(args.scenario, args.seed, Path(d) / "large", args.workers)
        per = report(Path(args.scenario).stem, wall, result)
    print(f"-> wall {wall:.0f} s (target <= {WALL_TARGET_S:.0f} s: "
          f"{'met' if wall <= WALL_TARGET_S else 'NOT met'}); cost per unit and sim s "
          f"{per / base:.2f}x the default's (target <= {PER_UNIT_TARGET}: "
          f"{'met' if per / base <= PER_UNIT_TARGET else 'NOT met'})")


if __name__ == "__main__":
    main()
