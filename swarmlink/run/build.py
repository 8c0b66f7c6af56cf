"""A scenario's parts, built one way for both modes: the same configurations, objects in fast mode
and the command lines of the same parts' processes in sitl mode.

Per unit: a glider SITL (:mod:`swarmlink.parts.vehicle`), an agent
(:mod:`swarmlink.parts.agent`) and a MicaZ radio; once per swarm the RF medium and the radios'
host (:mod:`swarmlink.parts.radio.host`) and the swarm hub (:mod:`swarmlink.parts.hub`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from swarmlink.adapters.mavlink.codec import signing_for
from swarmlink.adapters.mavlink.transport import Address
from swarmlink.parts.agent.config import AgentConfig
from swarmlink.parts.agent.node import Agent
from swarmlink.parts.clock import Clock
from swarmlink.parts.vehicle.airframe import InitialState
from swarmlink.parts.vehicle.node import SitlNode, make_node
from swarmlink.run.children import python_module
from swarmlink.scenario import Scenario
from swarmlink.scenario.args import scenario_argv

FDM_RATE_HZ = 100  # JSBSim steps per sim second: a whole multiple of every controller rate we run


def release_states(scn: Scenario) -> list[InitialState]:
    """Where each glider starts: the release pattern at its release altitude above the origin."""
    z = scn.release_positions()
    lat, lon, _ = scn.origin.to_geodetic(z.real, z.imag, np.zeros(z.size))
    ground = scn.origin.alt0_m
    alt = scn.release_altitudes_m()
    return [
        InitialState(float(lat[k]), float(lon[k]), ground + float(alt[k]), float(h),
                     scn.units.airspeed_m_s, terrain_alt_m=ground)
        for k, h in enumerate(scn.release_headings_deg())
    ]


def vehicles(scn: Scenario, clock: Clock, outs: tuple[Address, ...],
             units: range | None = None) -> list[SitlNode]:
    """Each unit's SITL vehicle (every unit's, or those of ``units``) on ``clock``, streaming to
    ``outs`` as well as to its peers; its sim time 0 is ``scn.start_utc`` (SYSTEM_TIME, the
    signing timestamps)."""
    states = release_states(scn)
    return [
        make_node(states[k], clock, system_id=k + 1, aircraft=scn.units.aircraft,
                  fdm_rate_hz=FDM_RATE_HZ, outs=outs, unix_epoch_s=scn.start_utc.timestamp(),
                  signing=signing_for(scn.mavlink.signing_key), params=vehicle_params(scn))
        for k in (range(scn.n_units) if units is None else units)
    ]


def vehicle_params(scn: Scenario) -> dict[str, float]:
    """What each vehicle starts with that the scenario says (its parameter file)."""
    return {"ORBIT_RADIUS_M": scn.units.orbit_radius_m,
            "FINAL_GLIDE": 1.0 if scn.units.final_glide else 0.0}


def agents(scn: Scenario, units: range | None = None) -> list[Agent]:
    """Each unit's agent (every unit's, or those of ``units``)."""
    areas = scn.formation_areas()  # once for every agent: building the weights takes a while
    return [Agent(AgentConfig.from_scenario(scn, k, areas))
            for k in (range(scn.n_units) if units is None else units)]


# --- sitl mode: the same parts as processes ------------------------------------------------------
def bus_argv() -> list[str]:
    return python_module("swarmlink.parts.radio", "bus", "--port", 0)


def hub_argv(scn: Scenario, bus: str, counters: str) -> list[str]:
    return python_module("swarmlink.parts.hub", *scenario_argv(scn), "--bus", bus, "--port", 0,
                         "--counters", counters)


def vehicle_argv(k: int, st: InitialState, out: str, aircraft: str, horizon_s: float,
                 counters: str, also_out: Sequence[str] = (),
                 params: Mapping[str, float] | None = None) -> list[str]:
    """``swarmlink-sitl`` for unit k, lock-stepped: it waits for the orchestrator's SIM_STEP
    before it flies, so every unit is released at the same sim instant however long the
    processes took to start. Its clock is the orchestrator's alone (``out`` is where it streams
    to and where the steps come from) and ends at ``horizon_s``. ``also_out``: more listeners
    of its stream (the ground-station router)."""
    flags = {
        "--instance": k, "--port": 0, "--out": out, "--clock-from": out.removeprefix("udp:"),
        "--horizon-s": horizon_s, "--counters": counters, "--lat": st.lat_deg, "--lon": st.lon_deg,
        "--alt-m": st.alt_m, "--terrain-alt-m": st.terrain_alt_m, "--heading-deg": st.heading_deg,
        "--airspeed-m-s": st.airspeed_m_s, "--aircraft": aircraft,
        "--fdm-rate-hz": FDM_RATE_HZ,
    }  # fmt: skip
    return python_module("swarmlink.parts.vehicle", "--lockstep",
                         *(x for kv in flags.items() for x in kv),
                         *(x for url in also_out for x in ("--out", url)),
                         *(x for n, v in (params or {}).items() for x in ("--param", f"{n}={v!r}")))


def agent_argv(
    scn: Scenario, k: int, vehicle_port: int, hub_port: int, bus: str, tracks: str, counters: str
) -> list[str]:
    return python_module(
        "swarmlink.parts.agent", *scenario_argv(scn), "--unit", k,
        "--vehicle", f"127.0.0.1:{vehicle_port}", "--hub", f"127.0.0.1:{hub_port}", "--bus", bus,
        "--tracks", tracks, "--counters", counters,
    )  # fmt: skip


def radiohost_argv(scn: Scenario, bus: str, can_log: str | None, counters: str) -> list[str]:
    log_args = ["--can-log", can_log] if can_log is not None else []
    return python_module("swarmlink.parts.radio.host", *scenario_argv(scn), "--bus", bus,
                         *log_args, "--counters", counters)
