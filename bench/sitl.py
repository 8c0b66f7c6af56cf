"""Benchmark one glider SITL against bare JSBSim stepping measured in the same run.

    .venv/bin/python bench/sitl.py              # real-time factor and CPU share
    .venv/bin/python bench/sitl.py --envelope   # also the glider's measured figures (README)

Targets (README, Benchmarks): free-running real-time factor >= 100×; CPU share at 1× real time <= 3% of a
core. Both are printed beside the same quantity for bare JSBSim (the baseline), and as a ratio.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import jsbsim
from pymavlink import mavutil

from swarmlink.parts.clock import StepClock
from swarmlink.parts.vehicle.airframe import DEFAULT_AIRCRAFT, MINISGS_ENVELOPE, InitialState
from swarmlink.parts.vehicle.autopilot import (
    G_M_S2,
    AttitudeSetpoint,
    Autopilot,
    PositionSetpoint,
    Setpoint,
    VelocitySetpoint,
)
from swarmlink.parts.vehicle.fdm import FT_M, KT_M_S
from swarmlink.parts.vehicle.node import make_node
from swarmlink.run.children import Child, python_module

FDM_RATE_HZ = 100
START = InitialState(47.0, 8.0, 900.0, airspeed_m_s=7.0, terrain_alt_m=400.0)  # 500 m to glide


def bare_jsbsim_rtf(sim_s: float) -> float:
    """JSBSim alone, same model, same rate, no autopilot, no MAVLink."""
    jsbsim.FGJSBBase().debug_lvl = 0
    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    fdm.load_model(DEFAULT_AIRCRAFT)
    fdm.set_dt(1.0 / FDM_RATE_HZ)
    fdm["ic/h-sl-ft"] = START.alt_m / FT_M
    fdm["ic/terrain-elevation-ft"] = START.terrain_alt_m / FT_M
    fdm["ic/vc-kts"] = START.airspeed_m_s / KT_M_S
    fdm.run_ic()
    n = int(sim_s * FDM_RATE_HZ)
    t0 = time.perf_counter()
    for _ in range(n):
        fdm.run()
    return sim_s / (time.perf_counter() - t0)


def sitl_rtf(sim_s: float) -> float:
    """The whole vehicle free-running: JSBSim, autopilot, MAVLink streams encoded (no socket)."""
    clock = StepClock()
    node = make_node(START, clock)
    t0 = time.perf_counter()
    k = 0
    while node.time_s < sim_s:
        if k % 2 == 0:
            node.glider.autopilot.command(VelocitySetpoint(7.0 * math.cos(k / 50), 7.0), node.time_s)
        clock.advance(0.1)
        node.advance()
        node.data_to_send()
        k += 1
    return sim_s / (time.perf_counter() - t0)


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def sitl_cpu_share(wall_s: float) -> float:
    """CPU share of a SITL process at 1× real time with a client receiving its stream."""
    with Child("sitl", python_module("swarmlink.parts.vehicle", "--port", 0, "--speedup", 1)) as p:
        port = p.ready.address("udp")[1]
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        c0, t0 = cpu_s(p.proc.pid), time.monotonic()
        n = 0
        while time.monotonic() - t0 < wall_s:
            if conn.recv_match(blocking=True, timeout=0.2) is not None:
                n += 1
            if n % 50 == 0:
                conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        share = (cpu_s(p.proc.pid) - c0) / (time.monotonic() - t0)
        conn.close()
    return share


def envelope() -> None:
    """Measured figures of the default glider: steady glides and the tightest turn."""
    print(f"\n{DEFAULT_AIRCRAFT}: steady straight glides (velocity setpoint, still air)")
    print(f"{'airspeed m/s':>13} {'sink m/s':>9} {'L/D':>6}")
    for v in (MINISGS_ENVELOPE.airspeed_min_m_s, 6.0, 7.0, 8.0, 10.0, 12.0,
              MINISGS_ENVELOPE.airspeed_max_m_s):
        clock = StepClock()
        node = make_node(START, clock)
        samples = []
        while node.time_s < 90.0:
            node.glider.autopilot.command(VelocitySetpoint(v, 0.0), node.time_s)
            clock.advance(0.2)
            node.advance()
            if node.time_s > 60.0:
                samples.append(node.glider.aircraft_state())
        va = sum(s.airspeed_m_s for s in samples) / len(samples)
        sink = sum(s.v_down_m_s for s in samples) / len(samples)
        print(f"{va:13.2f} {sink:9.3f} {math.sqrt(max(va**2 - sink**2, 0)) / sink:6.1f}")
    bank = MINISGS_ENVELOPE.bank_max_rad
    pts = circle(AttitudeSetpoint(bank, math.radians(-6.0)))
    r, va, sink = circle_figures(pts, None)
    print(f"attitude hold at the {math.degrees(bank):.0f}° bank limit, pitch -6°: radius {r:.1f} m "
          f"at {va:.2f} m/s, sink {sink:.2f} m/s "
          f"(level coordinated turn V²/(g tan φ) would give {va**2 / (G_M_S2 * math.tan(bank)):.1f} m)")
    for radius in (1.0, 30.0):
        pts = circle(PositionSetpoint(0.0, 60.0, radius_m=radius))
        r, va, sink = circle_figures(pts, (0.0, 60.0))
        flown = Autopilot(MINISGS_ENVELOPE).orbit_radius_for(radius)
        radii = [math.hypot(s.north_m, s.east_m - 60.0) for s in pts]
        print(f"position orbit, {radius:g} m asked ({flown:g} m flown): radius {r:.1f} m "
              f"[{min(radii):.1f}, {max(radii):.1f}] at {va:.2f} m/s, sink {sink:.2f} m/s")


def circle(sp: Setpoint) -> list:
    """States of the last 40 s of a 100 s flight holding ``sp``."""
    clock = StepClock()
    node = make_node(START, clock)
    pts = []
    while node.time_s < 100.0:
        node.glider.autopilot.command(sp, node.time_s)
        clock.advance(0.1)
        node.advance()
        if node.time_s > 60.0:
            pts.append(node.glider.aircraft_state())
    return pts


def circle_figures(pts: list, centre: tuple[float, float] | None) -> tuple[float, float, float]:
    """Mean radius about ``centre`` (or the track's centroid), mean airspeed, mean sink rate."""
    cn, ce = centre or (sum(s.north_m for s in pts) / len(pts), sum(s.east_m for s in pts) / len(pts))
    r = sum(math.hypot(s.north_m - cn, s.east_m - ce) for s in pts) / len(pts)
    return (r, sum(s.airspeed_m_s for s in pts) / len(pts),
            sum(s.v_down_m_s for s in pts) / len(pts))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-s", type=float, default=300.0, help="sim seconds per RTF measurement")
    ap.add_argument("--wall-s", type=float, default=10.0, help="wall seconds of the CPU run")
    ap.add_argument("--envelope", action="store_true", help="also print the glider's figures")
    args = ap.parse_args(argv)
    bare = bare_jsbsim_rtf(args.sim_s)
    full = sitl_rtf(args.sim_s)
    print(f"free-running real-time factor ({FDM_RATE_HZ} Hz FDM, {args.sim_s:g} s sim):")
    print(f"  bare JSBSim {bare:10.0f}×")
    print(f"  SITL        {full:10.0f}×   ratio SITL/bare {full / bare:.3f}   target >= 100×: "
          f"{'met' if full >= 100 else 'NOT met'}")
    share = sitl_cpu_share(args.wall_s)
    bare_share = 1.0 / bare  # bare JSBSim's CPU per real second at 1×
    print(f"CPU share at 1× real time ({args.wall_s:g} s wall, UDP client attached):")
    print(f"  bare JSBSim {100 * bare_share:9.2f}% of a core")
    print(f"  SITL        {100 * share:9.2f}% of a core   ratio SITL/bare {share / bare_share:.1f}"
          f"   target <= 3%: {'met' if share <= 0.03 else 'NOT met'}")
    if args.envelope:
        envelope()
    return 0


if __name__ == "__main__":
    sys.exit(main())
