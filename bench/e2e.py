"""End-to-end figures (not a test), each beside a baseline measured in the same run.

    python bench/e2e.py [--workers 2] [--sitl [--sitl-units 12,25,50] [--sitl-speedup X]]
    # --sitl: minutes

1. Agent latency, GLOBAL_POSITION_INT in -> setpoint out (the sans-I/O core: parse, controller,
   reference step, encode), p50/p99 at N = 12 and 50 peers known (target p99 <= 5 ms).
2. Fast-mode throughput ÷ bare JSBSim stepping of the same N gliders for the same sim time
   (target >= 0.2, goal 0.3; each wall time the best of three): what the agents, radios, hub and
   recording cost on top of the flight model; beside it the same SITL nodes stepped alone, the
   ceiling no swarm-side speed-up can pass. Then the same with the units stepped in ``--workers``
   processes (``swarmlink run --workers``): its ratio is against the same one-process baseline,
   so it uses two cores where the baseline uses one.
3. (--sitl) sitl mode at N = 12, 25, 50 and the default speedup (or X): the real-time factor (sim
   seconds the vehicles advanced per wall second, against the speedup asked for) and whether the
   agents and radios kept up (ticks and packets made ÷ due): the orchestrator steps the vehicles,
   so their factor alone reads ~1.00 even when the other processes fall behind.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import jsbsim

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import Encoder
from swarmlink.adapters.mavlink.messages import GlobalPosition
from swarmlink.parts.agent.config import AgentConfig
from swarmlink.parts.agent.node import Agent
from swarmlink.parts.clock import StepClock
from swarmlink.run import build
from swarmlink.run.fast import FastSwarm
from swarmlink.run.recording import Recorder
from swarmlink.run.sitl import run_sitl


def position(scn: scenario.Scenario, sysid: int, east: float, north: float, t_ms: int) -> bytes:
    lat, lon, _ = scn.origin.to_geodetic(east, north, 0.0)
    pos = GlobalPosition(t_ms, float(lat), float(lon), 0.0, 150.0, 10.0, 0.0, 0.0)
    return Encoder(sysid, 1).pack(pos.to_mavlink())


def agent_latency(n: int, ticks: int = 400) -> tuple[float, float]:
    scn = scenario.default().with_overrides(units=n)
    fixed = dataclasses.replace(scn.controller, guard_from_vehicle=False)  # no vehicle to ask
    agent = Agent(AgentConfig.from_scenario(dataclasses.replace(scn, controller=fixed), 0))
    z0 = scn.release_positions()
    for j in range(1, n):
        agent.on_swarm(position(scn, j + 1, z0[j].real, z0[j].imag, 0), 0.0)
    lat_ms = []
    for k in range(ticks):
        t = 0.1 * (k + 1)
        pkt = position(scn, 1, z0[0].real + k, z0[0].imag, int(t * 1000))
        for j in range(1, n):  # keep the peers fresh (outside the timed span)
            agent.controller.peers[j].t_rx_s = t
        t0 = time.perf_counter()
        agent.on_vehicle(pkt, t)
        out = agent.tick(t)
        lat_ms.append((time.perf_counter() - t0) * 1e3)
        assert out.to_vehicle
    lat_ms.sort()
    return statistics.median(lat_ms), lat_ms[int(0.99 * len(lat_ms)) - 1]


def bare_jsbsim_s(n: int, sim_s: float) -> float:
    """Wall time for n bare JSBSim minisgs instances to fly sim_s at 100 Hz (the baseline)."""
    fdms = []
    for _ in range(n):
        f = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        f.set_debug_level(0)
        f.set_dt(0.01)
        f.load_model("minisgs")
        f["ic/h-sl-ft"] = 1000.0
        f["ic/vc-kts"] = 23.0
        f.run_ic()
        fdms.append(f)
    t0 = time.perf_counter()
    for _ in range(round(sim_s / 0.01)):
        for f in fdms:
            f.run()
    return time.perf_counter() - t0


def vehicles_only_s(n: int, sim_s: float) -> float:
    """Wall time for fast mode's n SITL nodes alone (JSBSim, autopilot, MAVLink streams; no agents,
    radios or hub) to fly sim_s, stepped as fast mode steps them: the ceiling of fast mode's ratio."""
    scn = scenario.default().with_overrides(units=n)
    clock = StepClock()
    nodes = build.vehicles(scn, clock, outs=())
    dt = 1.0 / scn.controller.rate_hz
    t0 = time.perf_counter()
    for _ in range(round(sim_s / dt)):
        clock.advance(dt)
        for node in nodes:
            node.advance()
            node.data_to_send()
    return time.perf_counter() - t0


REPEATS = 3  # each wall time is the best of this many runs: the machine's noise only adds


def fast_run(scn: scenario.Scenario, workers: int = 1) -> tuple[float, dict[str, float]]:
    """Wall s of a fast run of ``scn`` (outputs not written; the workers started before the clock
    starts, as the vehicles are built), and each part's loops' share."""
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(Path(d), scn)
        swarm = FastSwarm(scn, rec, timed=True, workers=workers)
        t0 = time.perf_counter()
        swarm.run()
        wall = time.perf_counter() - t0
        swarm.close()
        rec.close()
    assert swarm.part_s is not None
    return wall, swarm.part_s


def fast_ratio(n: int, sim_s: float, workers: int) -> tuple[float, float, float]:
    """(fast mode's wall s in one process, with ``workers``, bare JSBSim's wall s) for n units and
    sim_s, each the best of ``REPEATS``, interleaved so that a slow spell of the machine hits all
    alike."""
    scn = dataclasses.replace(scenario.default().with_overrides(units=n), time_limit_s=sim_s)
    walls, parallel, bares = [], [], []
    for _ in range(REPEATS):
        walls.append(fast_run(scn)[0])
        parallel.append(fast_run(scn, workers)[0] if workers > 1 else walls[-1])
        bares.append(bare_jsbsim_s(n, sim_s))
    return min(walls), min(parallel), min(bares)


def sitl_figures(n: int, sim_s: float, speedup: float | None = None) -> dict:
    """``outcome.json``'s ``sitl`` block for N units (default speedup unless given), every process
    running, with ``died``: the processes that died or were killed meanwhile (the events')."""
    scn = scenario.default().with_overrides(units=n, speedup=speedup)
    scn = dataclasses.replace(scn, time_limit_s=sim_s)
    with tempfile.TemporaryDirectory() as d:
        result = run_sitl(scn, Path(d), progress=False)
    died = [e["process"] for e in result["events"] if e["event"] in ("died", "killed")]
    return {**result["sitl"], "died": died}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--workers", type=int, default=2,
                   help="fast mode's processes for the second ratio (default: 2; 1: none)")
    p.add_argument("--sitl", action="store_true", help="also measure sitl-mode real-time factors")
    p.add_argument("--sitl-units", default="12,25,50", help="swarm sizes for --sitl (comma list)")
    p.add_argument("--sitl-speedup", type=float, default=None,
                   help="speedup for --sitl (default: the scenario's)")
    args = p.parse_args()
    p50_ms = {}
    for n in (12, 50):
        p50, p99 = agent_latency(n)
        p50_ms[n] = p50
        print(f"agent latency N={n}: p50 {p50:.2f} ms, p99 {p99:.2f} ms (target p99 <= 5 ms)")
    for n in (12,):
        sim_s = 60.0
        wall, parallel, bare = fast_ratio(n, sim_s, args.workers)
        alone = min(vehicles_only_s(n, sim_s) for _ in range(REPEATS))
        print(
            f"fast mode N={n}, {sim_s:g} sim s: {wall:.1f} s wall vs bare JSBSim {bare:.1f} s "
            f"-> throughput ratio {bare / wall:.2f} (target >= 0.2, goal 0.3); its {n} SITL nodes "
            f"alone {alone:.1f} s -> ceiling {bare / alone:.2f}"
        )
        if args.workers > 1:
            print(
                f"  with --workers {args.workers}: {parallel:.1f} s wall -> throughput ratio "
                f"{bare / parallel:.2f} against the same one-process JSBSim ({wall / parallel:.2f}x "
                f"one process's speed, on {args.workers} processes)"
            )
        # what the 0.3 target leaves, per unit and controller tick, for everything but JSBSim
        unit_ticks = n * sim_s * scenario.default().controller.rate_hz
        budget_us = (bare / 0.3 - bare) / unit_ticks * 1e6
        print(
            f"  the 0.3 target leaves {budget_us:.0f} µs per unit per controller tick beyond "
            f"JSBSim; the SITL node's own Python takes {(alone - bare) / unit_ticks * 1e6:.0f} µs "
            f"of it and an agent tick (p50, N={n}) {p50_ms[n] * 1e3:.0f} µs"
        )
    if args.sitl:
        for n in (int(x) for x in args.sitl_units.split(",")):
            f = sitl_figures(n, sim_s=60.0, speedup=args.sitl_speedup)
            print(
                f"sitl mode N={n}: real-time factor {f['real_time_factor']:.2f} (speedup asked "
                f"{f['speedup']:g} -> ratio {f['real_time_factor'] / f['speedup']:.2f}); kept up: "
                f"agent ticks {f['agent_tick_ratio']}, radio packets {f['radio_tx_ratio']}"
            )


if __name__ == "__main__":
    main()
