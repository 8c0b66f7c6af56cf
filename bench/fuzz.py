"""Fuzzing live processes (not a test): malformed MAVLink at a SITL, its agent and the hub,
malformed CAN frames at the radio host; every process must survive and count what it refused.

    python bench/fuzz.py [--count 100000] [--seed 0]

Prints per process whether it is alive, what its counters say it refused, and its resident
memory growth over the flood beside the 20 MB bound (the baseline is the same process before the
flood, measured in this run). The kinds sent are those of ``swarmlink.testing.fuzz``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from swarmlink.testing.fuzz import CAN_KINDS, MAVLINK_KINDS, fuzz_swarm
from swarmlink.testing.processes import Processes

MEMORY_MB = 20.0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--count", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    print(f"MAVLink kinds: {', '.join(MAVLINK_KINDS)}; CAN kinds: {', '.join(CAN_KINDS)}")
    with tempfile.TemporaryDirectory() as tmp:
        procs = Processes(Path(tmp))
        t0 = time.monotonic()
        try:
            results = fuzz_swarm(procs, Path(tmp), args.count, args.seed)
        finally:
            procs.close()
        wall = time.monotonic() - t0
    bad = 0
    for r in results:
        ok = r.alive and not r.traceback and r.rejected is not None and r.rss_growth_mb < MEMORY_MB
        bad += not ok
        print(f"{r.target:<10} sent {r.sent:>7}  alive {r.alive!s:<5} traceback {r.traceback!s:<5} "
              f"memory +{r.rss_growth_mb:.1f} MB ({r.rss_growth_mb / MEMORY_MB:.2f} of the "
              f"{MEMORY_MB:g} MB bound)  log lines {r.log_lines}  refused {r.rejected}")
    print(f"{len(results) - bad}/{len(results)} processes survived within bounds; {wall:.0f} s wall")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
