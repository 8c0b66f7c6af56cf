"""The controller daemon as a sans-I/O object (real MAVLink bytes), and its loop over real UDP."""

import dataclasses
import math
import random

import numpy as np
import pytest

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import Encoder, mavlink
from swarmlink.adapters.mavlink.messages import POSITION_ONLY, VELOCITY_ONLY
from swarmlink.parts.agent.config import AgentConfig, guarded_areas
from swarmlink.parts.agent.endpoint import COMP_AGENT
from swarmlink.parts.agent.node import GUARD_SETTLE_S, Agent

M = mavlink
SCN = scenario.default().with_overrides(units=3)


@pytest.fixture
def agent() -> Agent:
    return Agent(AgentConfig.from_scenario(SCN, 0))


def test_position_mode_sends_a_position_only_global_target(agent: Agent, position_datagram, parse_datagrams):
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    out = agent.tick(0.1)
    msgs = parse_datagrams(out.to_vehicle)
    sp = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"]
    assert len(sp) == 1 and sp[0].type_mask == POSITION_ONLY
    assert sp[0].target_system == 1 and sp[0].coordinate_frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    # the first tick also asks for the airspeed and drops the ATTITUDE stream, until ACKed
    cmds = {m.command for m in msgs if m.get_type() == "COMMAND_LONG"}
    assert cmds == {M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_SET_MESSAGE_INTERVAL}
    ack = Encoder(1, 1).pack(M.MAVLink_command_ack_message(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED,
                                                            0, 0, 1, COMP_AGENT))
    agent.on_vehicle(ack, 0.5)
    agent.on_vehicle(position_datagram(1, -799, 0), 1.1)
    later = parse_datagrams(agent.tick(1.2).to_vehicle)
    assert {m.command for m in later if m.get_type() == "COMMAND_LONG"} == {M.MAV_CMD_SET_MESSAGE_INTERVAL}


@pytest.mark.parametrize("output,kind", [("velocity", "SET_POSITION_TARGET_GLOBAL_INT"),
                                         ("attitude", "SET_ATTITUDE_TARGET")])
def test_other_output_modes(output: str, kind: str, position_datagram, parse_datagrams):
    base = AgentConfig.from_scenario(SCN, 0)
    cfg = dataclasses.replace(base, controller=dataclasses.replace(base.controller, output=output))
    a = Agent(cfg)
    a.on_vehicle(position_datagram(1, -800, 0), 0.0)
    (sp,) = [m for m in parse_datagrams(a.tick(0.1).to_vehicle) if m.get_type() == kind]
    if output == "velocity":
        assert sp.type_mask == VELOCITY_ONLY
        assert math.hypot(sp.vx, sp.vy) == pytest.approx(SCN.units.airspeed_m_s)
        assert sp.vy > 0  # the area is east of the release: fly east
    else:
        assert abs(sp.q[0] ** 2 + sp.q[1] ** 2 + sp.q[2] ** 2 + sp.q[3] ** 2 - 1) < 1e-6


def test_stale_own_position_holds_then_stops(agent: Agent, position_datagram, parse_datagrams):
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    first = agent.tick(0.1)
    z_ref = agent.controller.z_ref
    hold = agent.tick(0.1 + 1.5)  # own fix 1.6 s old: > own_stale_s
    assert hold.record.setpoint == "hold" and agent.controller.z_ref == z_ref  # it stopped
    assert first.to_vehicle[-1] in hold.to_vehicle  # the last setpoint is repeated
    gone = agent.tick(0.1 + 6.0)  # > failsafe_s
    assert gone.record.setpoint == "none"
    assert not [m for m in parse_datagrams(gone.to_vehicle) if m.get_type().startswith("SET_")]


def test_a_late_tick_moves_the_reference_by_the_sim_time_it_covers(position_datagram):
    """A loaded process ticks late: its reference must cover the elapsed sim time (up to the cap),
    or sitl mode's dynamics would depend on the machine."""
    on_time, late = (Agent(AgentConfig.from_scenario(SCN, 0)) for _ in range(2))
    for ag in (on_time, late):
        ag.on_vehicle(position_datagram(1, -800, 0), 0.0)
        ag.tick(0.1)
    start = on_time.controller.z_ref
    assert late.controller.z_ref == start
    on_time.tick(0.2)
    late.tick(0.4)  # three periods late
    step_on_time = abs(on_time.controller.z_ref - start)
    step_late = abs(late.controller.z_ref - start)
    assert step_on_time > 0 and step_late > 2.5 * step_on_time
    # the catch-up is capped (MAX_CATCHUP periods), and a hold does not catch up afterwards
    assert late.controller.reference_dt(10.0) == pytest.approx(5 * late.cfg.dt_s)
    assert late.controller.reference_dt(10.1) == late.cfg.dt_s
    # lateness is not time: a second tick at the same instant, or a short one, covers what passed
    assert late.controller.reference_dt(10.1) == 0.0
    assert late.controller.reference_dt(10.14) == pytest.approx(0.04)


def test_peers_come_only_through_the_swarm_and_age_out(agent: Agent, position_datagram):
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    assert agent.tick(0.1).record.peers_known == 0  # its own vehicle is no peer
    agent.on_swarm(position_datagram(2, -800, 60), 0.2)
    agent.on_swarm(position_datagram(3, -800, -60), 0.2)
    assert agent.tick(0.3).record.peers_heard == 2
    agent.on_vehicle(position_datagram(1, -790, 0), 2.0)
    agent.on_swarm(position_datagram(2, -790, 60), 2.0)
    # unit 3 unheard for 3.3 s > 3 s: no longer heard (it is held: tests/parts/agent/test_network.py)
    assert agent.tick(3.5).record.peers_heard == 1


def test_a_peer_counts_with_its_reference_point_when_its_agent_is_heard(
    agent: Agent, position_datagram, parse_datagrams
):
    other = Agent(AgentConfig.from_scenario(SCN, 1))
    other.on_vehicle(position_datagram(2, -800, 60), 0.0)
    swarm = other.tick(0.1).to_swarm  # its heartbeat and its reference point
    kinds = {m.get_type() for m in parse_datagrams(swarm)}
    assert {"HEARTBEAT", "POSITION_TARGET_GLOBAL_INT"} <= kinds
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    agent.on_swarm(position_datagram(2, -700, 300), 0.0)  # where unit 1's glider is, circling
    for data in swarm:
        agent.on_swarm(data, 0.1)
    seen = agent.controller.visible(0.2)
    assert list(seen) == [1] and seen[1] is agent.controller.peer_refs[1]
    z = agent.controller.local([seen[1]])[0]
    assert abs(z - (-800 + 60j)) < 1.0  # the reference (its release point), not the glider


def test_garbage_from_the_network_is_counted_never_raised(agent: Agent, position_datagram):
    rng = random.Random(5)
    for _ in range(2000):
        agent.on_swarm(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))), 0.0)
        agent.on_vehicle(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))), 0.0)
    ep = agent.endpoint
    assert ep.swarm_parser.rejected > 1000 and ep.vehicle_parser.rejected > 1000
    agent.on_swarm(position_datagram(200, 0, 0), 0.0)  # a system id that is not one of ours
    assert ep.rejected_peer_msgs >= 1 and not agent.controller.peers


def test_landed_is_the_vehicles_word_not_a_height(agent: Agent, position_datagram):
    """A glider floats in ground effect below 0.5 m; the agent steers until the vehicle says
    EXTENDED_SYS_STATE landed_state ON_GROUND (it used to stop at 0.5 m and the glider flew off)."""
    agent.on_vehicle(position_datagram(1, -800, 0, alt_m=0.3), 0.0)
    assert agent.tick(0.1).record.setpoint == "position"
    landed = M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_ON_GROUND)
    agent.on_vehicle(Encoder(1, 1).pack(landed), 0.15)
    agent.on_vehicle(position_datagram(1, -800, 0, alt_m=0.0), 0.15)
    assert agent.tick(0.2).record.setpoint == "none"


def test_the_agents_judge_the_switch_on_the_circle_of_the_area_they_steer_into():
    """The stage-1 circle is the guarded contour's, so a reference inside the circle is also inside
    the contour stage 2 steers it into (docs/theory.md §5, §17)."""
    default = scenario.default()
    (area,) = guarded_areas(default.formation_areas(), default.controller.guard_m)
    centre, radius = area.circle
    real = default.contours()[0]
    assert radius == pytest.approx(real.stage1_circle[1] - default.controller.guard_m, abs=0.5)
    rim = centre + radius * np.exp(1j * np.linspace(0, 2 * np.pi, 64, endpoint=False))
    assert area.contour.winding_number(rim * (1 - 1e-6)).all()


def _param_value(name: str, value: float) -> bytes:
    return Encoder(1, 1).pack(M.MAVLink_param_value_message(name.encode(), value,
                                                            M.MAV_PARAM_TYPE_REAL32, 4, 1))


def test_the_guard_is_asked_for_until_the_release_is_under_way(position_datagram, parse_datagrams,
                                                                caplog):
    """An autopilot that knows ORBIT_RADIUS_M but not our FINAL_GLIDE: both asked once a second
    for GUARD_SETTLE_S after the release; then it counts as circling down, on its orbit."""
    agent = Agent(AgentConfig.from_scenario(SCN, 0))
    asked = []
    for k in range(80):
        t = k / 10
        agent.on_vehicle(position_datagram(1, -800 + t, 0, t_ms=int(t * 1000)), t)
        if k == 25:
            agent.on_vehicle(_param_value("ORBIT_RADIUS_M", 40.0), t)
        msgs = parse_datagrams(agent.tick(t + 0.05).to_vehicle)
        asked += [(t, m.param_id) for m in msgs if m.get_type() == "PARAM_REQUEST_READ"
                  and m.target_system == 1]
    assert GUARD_SETTLE_S == 5.0
    assert [t for t, p in asked if p == "FINAL_GLIDE"] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert [t for t, p in asked if p == "ORBIT_RADIUS_M"] == [0.0, 1.0, 2.0]  # then answered
    assert agent.cfg.controller.guard_m == 45.0 and "inset by 45 m" in caplog.text
    agent.on_vehicle(_param_value("ORBIT_RADIUS_M", 50.0), 8.1)  # too late: under way
    assert agent.cfg.controller.guard_m == 45.0 and "ORBIT_RADIUS_M is now 50" in caplog.text
    agent.on_vehicle(_param_value("ORBIT_RADIUS_M", 50.0), 9.0)  # a station listing the params
    assert caplog.text.count("ORBIT_RADIUS_M is now 50") == 1  # said once per change


def test_a_vehicle_that_says_nothing_keeps_the_scenarios_guard(position_datagram, caplog):
    agent = Agent(AgentConfig.from_scenario(SCN, 0))
    for k in range(60):
        agent.on_vehicle(position_datagram(1, -800 + k / 10, 0, t_ms=100 * k), k / 10)
        agent.tick(k / 10 + 0.05)
    assert not agent.endpoint.pending_params and agent.cfg.controller.guard_m == 15.0
    assert "no ORBIT_RADIUS_M from its vehicle; the areas stay inset by 15 m" in caplog.text


def test_a_fixed_guard_asks_the_vehicle_nothing(position_datagram, parse_datagrams):
    fixed = dataclasses.replace(SCN, controller=dataclasses.replace(
        SCN.controller, guard_m=20.0, guard_from_vehicle=False))
    agent = Agent(AgentConfig.from_scenario(fixed, 0))
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    assert not [m for m in parse_datagrams(agent.tick(0.1).to_vehicle)
                if m.get_type() == "PARAM_REQUEST_READ"]
    agent.on_vehicle(_param_value("ORBIT_RADIUS_M", 50.0), 0.2)
    assert agent.cfg.controller.guard_m == 20.0
