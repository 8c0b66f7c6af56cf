"""The largest swarm sitl mode keeps up with at speedup 1 on this machine, and where the time goes
(not a test: minutes per size).

    python bench/max_n.py [--sizes 25,50] [--sim-s 60] [--search]

For each size N the default scenario with N units flies ``--sim-s`` sim seconds in sitl mode at
speedup 1, every process running. It keeps up when its agents made ≥ 0.98 of the controller ticks
due and its radio host ≥ 0.95 of the radio packets due (``outcome.json`` ``sitl``), and no
process died or was killed meanwhile (its ``events``). Printed per N:
those ratios, and the cores each kind of process used (CPU s ÷ wall s of the flight) beside the
machine's core count, the baseline they share. ``--search`` then goes on from the last size that
kept up, halving the step between it and the first that did not, to the nearest 5 units.
"""

from __future__ import annotations

import argparse
import os

from e2e import sitl_figures  # bench/ is the script's folder, first on sys.path

TICKS_MIN, PACKETS_MIN = 0.98, 0.95  # what "keeps up" means here
RESOLUTION = 5  # units: the search stops when it brackets the limit this closely


def keeps_up(n: int, sim_s: float) -> bool:
    f = sitl_figures(n, sim_s, speedup=1.0)
    ticks, packets = f["agent_tick_ratio"], f["radio_tx_ratio"]
    ok = (ticks is not None and packets is not None and ticks >= TICKS_MIN
          and packets >= PACKETS_MIN and not f["died"])  # a dead process keeps up with nothing
    cores = f.get("cores_used") or {}
    where = ", ".join(f"{k} {v:.2f}" for k, v in sorted(cores.items(), key=lambda kv: -kv[1]))
    print(f"N={n}: real-time factor {f['real_time_factor']:.2f}; agent ticks {ticks}, radio packets "
          f"{packets}{'; died: ' + ', '.join(f['died']) if f['died'] else ''} -> "
          f"{'keeps up' if ok else 'falls behind'}; cores used {sum(cores.values()):.2f} "
          f"of {os.cpu_count()} ({where})", flush=True)
    return ok


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="25,50", help="swarm sizes to fly (comma list)")
    p.add_argument("--sim-s", type=float, default=60.0, help="sim seconds of flight per size")
    p.add_argument("--search", action="store_true", help="then bisect to the largest N that keeps up")
    args = p.parse_args()
    ok = {n: keeps_up(n, args.sim_s) for n in (int(x) for x in args.sizes.split(","))}
    while args.search:
        good = max((n for n, k in ok.items() if k), default=0)
        bad = min((n for n, k in ok.items() if not k and n > good), default=None)
        if bad is not None and bad - good <= RESOLUTION:
            break
        n = 2 * good if bad is None else (good + bad) // 2
        ok[n] = keeps_up(n, args.sim_s)
    good = max((n for n, k in ok.items() if k), default=0)
    print(f"largest N that kept up at speedup 1: {good or 'none'} (target 50 -> ratio "
          f"{good / 50:.2f})")


if __name__ == "__main__":
    main()
