"""Benchmark: the RF medium's cost, the airtime model's cost and the swarm channel's load.

    .venv/bin/python bench/medium.py [--seconds S]

1. One full CDMA evaluation (RSS, CIR, delivery for every link) at N = 100, 1000 (target ≤ 2 ms
   at N = 100), against the same CIR (5.1.1) computed link by link in Python at N = 100.
2. The airtime model (``radio.mac = "csma"``: CSMA-CA, then each packet judged against what
   overlapped it) per simulated second of N radios beaconing once a second, N = 100 and 1000,
   against judging each packet with a full CDMA evaluation (N² per packet), the way the medium
   did before it had airtime. Its cost per transmission should grow about as N.
3. The swarm's radios alone (firmware, medium, CAN frames in memory) on a 60 m grid for S
   simulated seconds at N = 12, 50, 100: channel load (airtime per second) and the share of
   beacons delivered, with the N(N − 1) ACK frames a second the feedback would need without the
   beacons' neighbour tables. (``bench/pdr.py`` has the whole swarm's packet delivery.)
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from swarmlink.adapters.can import decode
from swarmlink.laws import mac
from swarmlink.laws.channel import ChannelParams, Medium
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import Router, run_lockstep
from swarmlink.parts.radio.node import (
    DATA_PSDU_BYTES,
    LINK_ENTRIES_MAX,
    LINK_ENTRY_BYTES,
    NodeConfig,
    RadioNode,
)
from swarmlink.scenario.schema import SWARM_GAMMA_T_CSMA, SWARM_R0_DBM

TARGET_N100_S = 2e-3  # the target for one evaluation at N = 100 (README, Benchmarks)
SWARM = ChannelParams(r0_dbm=SWARM_R0_DBM, gamma_t=SWARM_GAMMA_T_CSMA)
BEACON_PSDU = DATA_PSDU_BYTES + LINK_ENTRY_BYTES * LINK_ENTRIES_MAX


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


def cdma_evaluation() -> None:
    rng = np.random.default_rng(0)
    params = ChannelParams(measurement_db=1.0, fading_db=2.0)
    results = {}
    for n in (100, 1000):
        medium = Medium(n, params, np.random.default_rng(1))
        pos = rng.uniform(0, 50, (n, 2))
        tx = rng.uniform(-25, 0, n)
        results[n] = best_of(lambda m=medium, p=pos, t=tx: m.evaluate(p, t), 20 if n == 100 else 5)
        print(f"N = {n:5d}: one CDMA evaluation {results[n] * 1e3:8.3f} ms")
    medium = Medium(100, params, np.random.default_rng(1))
    pos = rng.uniform(0, 50, (100, 2))
    tx = rng.uniform(-25, 0, 100)
    g = medium.gains_db(pos)
    base = best_of(lambda: per_link_cir(g, tx, 1e-10), 1)
    print(f"baseline (per-link Python CIR only, N = 100): {base * 1e3:8.1f} ms")
    print(f"ratio baseline / vectorised at N = 100: {base / results[100]:.0f}x")
    verdict = "meets" if results[100] <= TARGET_N100_S else "MISSES"
    print(f"target ≤ {TARGET_N100_S * 1e3:.0f} ms at N = 100: {verdict}")


def airtime_second(n: int, full_cdma: bool) -> tuple[float, int, float]:
    """One simulated second of n radios beaconing at seeded phases in a 540 m square, judged
    with the airtime model (or, as the baseline, one full CDMA evaluation per packet).
    Returns (wall seconds, packets on air, delivered share)."""
    rng = np.random.default_rng(n)
    pos = rng.uniform(0, 540, (n, 2))
    medium = Medium(n, SWARM, np.random.default_rng(1))
    tx = np.zeros(n)
    csma = mac.Csma(n, medium.rng)
    phases = np.sort(rng.uniform(0.0, 1.0, n))
    order = np.argsort(rng.uniform(size=n))
    recent: list[mac.Transmission] = []
    judged = delivered = 0

    def busy(node: int, t_s: float, on_air: list[mac.Transmission]) -> bool:
        nodes = [t.node for t in on_air]
        synced = [t.start_s + mac.SHR_S <= t_s + mac.CCA_S for t in on_air]
        return medium.cca_busy(pos, node, nodes, tx[nodes], synced)

    t0 = time.perf_counter()
    pending: list[mac.Transmission] = []
    for k, t in enumerate(np.r_[phases, 1.1]):
        started, _ = csma.run_until(float(t), busy)
        pending += started
        recent += started
        done = [p for p in pending if p.end_s < t]
        pending = [p for p in pending if p.end_s >= t]
        for p in done:
            if full_cdma:
                ev = medium.evaluate(pos, tx)
                ok = ev.delivered[p.node]
            else:
                over = [q for q in recent if q is not p and q.overlaps(p)]
                ok = medium.evaluate_packet(pos, p.node, 0.0, [q.node for q in over],
                                            tx[[q.node for q in over]]).delivered
            judged += n - 1
            delivered += int(ok.sum())
        if done:
            oldest = min((q.start_s for q in pending), default=float(t))
            recent = [q for q in recent if q.end_s > oldest]
        if k < n:
            csma.offer(int(order[k]), float(t), BEACON_PSDU, k)
    return time.perf_counter() - t0, csma.airtime_total_s / BEACON_PSDU, delivered / max(judged, 1)


def airtime_cost() -> None:
    for n in (100, 1000):
        wall, _, share = airtime_second(n, full_cdma=False)
        base, _, _ = airtime_second(n, full_cdma=True) if n == 100 else (math.nan, 0, 0)
        per_tx_us = wall / n * 1e6
        ratio = f", baseline {base * 1e3:.0f} ms, ratio {base / wall:.0f}x" if n == 100 else ""
        print(f"N = {n:5d}: airtime model {wall * 1e3:8.1f} ms per simulated second "
              f"({per_tx_us:.0f} µs per transmission, {share:.3f} of the beacons heard){ratio}")


def swarm_channel(seconds: float) -> None:
    print(f"swarm radios on a 60 m grid, {seconds:g} s, {LINK_ENTRIES_MAX} table entries a beacon "
          f"({mac.airtime_s(BEACON_PSDU) * 1e3:.2f} ms on air):")
    print("    N   load  delivered   ACK frames/s it saves")
    for n in (12, 50, 100):
        phase = np.random.default_rng([1, 1]).uniform(0.0, 1.0, n)
        peers = [RadioNode(NodeConfig(node_id=i + 1, role="peer", law="all_to_all", r_t_dbm=-60.0,
                                      period_s=1.0, phase_s=float(phase[i]))) for i in range(n)]
        side = math.ceil(math.sqrt(n))
        pos = np.c_[60.0 * np.c_[np.arange(n) % side, np.arange(n) // side], np.full(n, 300.0)]
        air = Air(list(range(1, n + 1)), pos, Medium(n, SWARM, np.random.default_rng(1)),
                  mac="csma", handoff_jitter_s=0.1)
        verdicts = []

        def tap(m, v=verdicts) -> None:
            f = decode(m)
            if f.name == "RADIO_RSSI" and f["kind"] == "data" and m.timestamp >= 5.0:
                v.append(f["delivered"] == "delivered")

        run_lockstep(Router([*peers, air], tap=tap), seconds, 0.1)
        print(f"  {n:3d}  {air.channel_load(seconds):5.3f}  {np.mean(verdicts):9.3f}   "
              f"{n * (n - 1):6d} ({n * (n - 1) * mac.airtime_s(DATA_PSDU_BYTES):.2f} s of air)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=30.0, help="simulated seconds of part 3")
    args = p.parse_args()
    cdma_evaluation()
    airtime_cost()
    swarm_channel(args.seconds)


if __name__ == "__main__":
    main()
