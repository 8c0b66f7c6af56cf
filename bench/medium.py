"""Benchmark: one full RF medium evaluation (RSS, CIR, delivery for every link) at N = 100, 1000.

Target: ≤ 2 ms at N = 100. Baseline, measured in the same run: the same CIR (5.1.1) computed link
by link in Python at N = 100, the way a first implementation would. Run:

    .venv/bin/python bench/medium.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from swarmlink.laws.channel import ChannelParams, Medium

TARGET_N100_S = 2e-3  # the target for one evaluation at N = 100 (README, Benchmarks)


def best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def per_link_cir(g_db: np.ndarray, tx_dbm: np.ndarray, eta_mw: float) -> np.ndarray:
    n = len(tx_dbm)
    s = 10.0 ** ((tx_dbm[:, None] + g_db) / 10.0)
    cir = np.full((n, n), np.nan)
    for i in range(n):
        for j in range(n):
            if i != j:
                interference = sum(s[k, j] for k in range(n) if k not in (i, j))
                cir[i, j] = s[i, j] / (interference + eta_mw)
    return cir


def main() -> None:
    rng = np.random.default_rng(0)
    params = ChannelParams(measurement_db=1.0, fading_db=2.0)
    results = {}
    for n in (100, 1000):
        medium = Medium(n, params, np.random.default_rng(1))
        pos = rng.uniform(0, 50, (n, 2))
        tx = rng.uniform(-25, 0, n)
        results[n] = best_of(lambda m=medium, p=pos, t=tx: m.evaluate(p, t), 20 if n == 100 else 5)
        print(f"N = {n:5d}: one evaluation {results[n] * 1e3:8.3f} ms")
    medium = Medium(100, params, np.random.default_rng(1))
    pos = rng.uniform(0, 50, (100, 2))
    tx = rng.uniform(-25, 0, 100)
    g = medium.gains_db(pos)
    base = best_of(lambda: per_link_cir(g, tx, 1e-10), 1)
    print(f"baseline (per-link Python CIR only, N = 100): {base * 1e3:8.1f} ms")
    print(f"ratio baseline / vectorised at N = 100: {base / results[100]:.0f}x")
    verdict = "meets" if results[100] <= TARGET_N100_S else "MISSES"
    print(f"target ≤ {TARGET_N100_S * 1e3:.0f} ms at N = 100: {verdict}")


if __name__ == "__main__":
    main()
