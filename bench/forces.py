"""Force-law throughput (not a test): vectorised ÷ per-pair loop at N = 200, K = 1000, and controller
steps per second at N = 10 000 with range-limited inter-member forces.

    python bench/forces.py

Targets (README, Benchmarks): ratio ≥ 100×; ≥ 10 steps/s at N = 10 000. The loop baseline is
measured in the same run on a subset of units and scaled per unit, so both sides see the same
machine load.
"""

from __future__ import annotations

import cmath
import math
import time

import numpy as np

from swarmlink.laws import forces
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Formation, FormationParams


def loop_forces(
    z: np.ndarray, rows: range, c: Contour, k_a: float, k_r: float, k_m: float
) -> np.ndarray:
    """The per-pair reference for units ``rows``: the chapter-3 law F_a + F_r + F_m (3.1.8–3.1.10)
    with Python loops over contour points (winding number by the Cauchy sum 2.3.13, then the
    integral) and over units."""
    eps2 = c.mean_segment_m**2
    out = np.zeros(len(rows), complex)
    zs, ws = c.z.tolist(), c.weights.tolist()
    for r, i in enumerate(rows):
        zi = complex(z[i])
        turn = 0.0
        for k in range(len(zs)):
            turn += cmath.phase((zs[k - 1] - zi) / (zs[k - 2] - zi))
        if round(abs(turn) / (2 * math.pi)):
            for zk, w in zip(zs, ws, strict=True):
                d = zi - zk
                out[r] += k_r * w * d / (abs(d) ** 2 + eps2) ** 1.5
        else:
            for zk, w in zip(zs, ws, strict=True):
                out[r] += k_a * w * (zk - zi)
        for j, zj in enumerate(z.tolist()):
            if i != j:
                d = zi - zj
                out[r] += k_m * d / abs(d) ** 3
    return out


def best_of(fn, repeat: int = 7, number: int = 10) -> float:
    """Seconds per call: the best of ``repeat`` runs of ``number`` calls (timeit's rule)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    c = Contour.appendix_i(5, 1, 0.7, 60, K=1000)
    z = rng.uniform(-250, 250, 200) + 1j * rng.uniform(-250, 250, 200)

    def vec() -> np.ndarray:
        n = c.winding_number(z)
        return (
            forces.attraction(z, c, 0.004, n)
            + forces.contour_repulsion(z, c, 4000.0, n)
            + forces.inter_member(z, 6e4)
        )

    t_vec = best_of(vec)
    # 20 of the 200 units, each against everything, best of 3 (scaled by 10 to all 200)
    t_loop = best_of(lambda: loop_forces(z, range(20), c, 0.004, 4000.0, 6e4), repeat=3, number=1) * 10
    ref = loop_forces(z, range(20), c, 0.004, 4000.0, 6e4)
    same = np.allclose(ref, vec()[:20], rtol=1e-8, atol=1e-9 * np.abs(ref).max())
    print(
        f"N=200 K=1000: vectorised {t_vec * 1e3:.2f} ms, per-pair loop {t_loop:.2f} s "
        f"(20 units timed, x10) -> ratio {t_loop / t_vec:.0f}x (target >= 100x); same forces: {same}"
    )

    big = Contour.appendix_i(5, 1, 0.5, 2000, K=1000)
    n = 10_000
    zb = rng.uniform(-5000, 5000, n) + 1j * rng.uniform(-5000, 5000, n)
    zb = zb[big.winding_number(zb) == 1][:n]
    params = FormationParams(
        k_A1=1e-4,
        k_A2=1e-4,
        k_R2=1e4,
        k_M=1e5,
        k_F=10.0,
        m=1.0,
        d_0=2.0,
        d_c=150.0,
        two_stage=False,
    )
    form = Formation.single(big, params, zb.size)
    v = np.zeros(zb.size, complex)
    t_step = best_of(lambda: form.control(zb, v), repeat=3, number=1)
    print(
        f"N={zb.size} inside, K=1000, d_c=150 m: {1 / t_step:.1f} controller steps/s (target >= 10)"
    )


if __name__ == "__main__":
    main()
