"""The agent when its peers or its whole network fall silent, and the stage switch under loss
(docs/theory.md §9.1, §17): real MAVLink bytes into a real Agent."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from swarmlink import scenario
from swarmlink.laws.formation import Stage, SwitchRule
from swarmlink.parts.agent.config import AgentConfig
from swarmlink.parts.agent.endpoint import AgentEndpoint
from swarmlink.parts.agent.node import Agent
from swarmlink.scenario.descent import switch_by_s

SCN = scenario.default().with_overrides(units=3)
CFG = AgentConfig.from_scenario(SCN, 0)
CENTRE, RADIUS = CFG.areas[0].circle  # of the guarded area the references are steered into


def _agent(**controller: object) -> Agent:
    cfg = dataclasses.replace(CFG, controller=dataclasses.replace(CFG.controller, **controller))
    return Agent(cfg)


def _agent_switching_by(seconds: float) -> Agent:
    return Agent(dataclasses.replace(CFG, switch_by_s=seconds))


def _fly(agent: Agent, position_datagram: Callable[..., bytes], t0: float, t1: float,
         east: float, north: float, peers: bool = False) -> list:
    """Tick every 0.1 s from t0 to t1, the own glider reporting from (east, north); ``peers``:
    units 2 and 3 report each tick too. Returns the tick records."""
    records = []
    for t in np.arange(t0, t1, 0.1):
        agent.on_vehicle(position_datagram(1, east, north, t_ms=int(t * 1000)), t)
        if peers:
            agent.on_swarm(position_datagram(2, east, north + 60), t)
            agent.on_swarm(position_datagram(3, east, north - 60), t)
        records.append(agent.tick(t + 0.05).record)
    return records


def test_a_silent_peer_is_held_until_peer_hold_s_then_dropped(position_datagram):
    agent = Agent(CFG)
    assert (CFG.controller.peer_age_limit_s, CFG.controller.peer_hold_s) == (3.0, 15.0)
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    agent.on_swarm(position_datagram(2, -800, 60), 0.0)
    agent.on_swarm(position_datagram(3, -800, -60), 0.0)
    first = agent.tick(0.1).record
    assert (first.peers_known, first.peers_heard) == (2, 2)
    held = agent.controller.peers[2]
    for t in (2.0, 8.0, 14.5):  # unit 2 keeps reporting, unit 3 fell silent at 0 s
        agent.on_vehicle(position_datagram(1, -790, 0), t)
        agent.on_swarm(position_datagram(2, -790, 60), t)
    rec = agent.tick(14.6).record  # 14.6 s silent: past peer_age_limit_s, within peer_hold_s
    assert (rec.peers_known, rec.peers_heard) == (2, 1)
    assert agent.controller.visible(14.6)[2] is held  # held at its last known point
    agent.on_vehicle(position_datagram(1, -790, 0), 15.1)
    agent.on_swarm(position_datagram(2, -790, 60), 15.1)
    rec = agent.tick(15.2).record  # 15.2 s silent: dropped
    assert (rec.peers_known, rec.peers_heard) == (1, 1) and 2 not in agent.controller.visible(15.2)
    assert 2 not in agent.controller.peers  # forgotten: no tick walks it again until it is heard


def test_a_held_peer_keeps_its_reference_point_not_its_glider(position_datagram):
    """A peer whose agent was heard is held by its reference, the point it steers by."""
    other = Agent(AgentConfig.from_scenario(SCN, 1))
    other.on_vehicle(position_datagram(2, -800, 60), 0.0)
    swarm = other.tick(0.1).to_swarm
    agent = Agent(CFG)
    agent.on_vehicle(position_datagram(1, -800, 0), 0.0)
    for data in swarm:
        agent.on_swarm(data, 0.1)
    agent.on_swarm(position_datagram(2, -700, 300), 0.2)  # its glider, circling, heard later
    held = agent.controller.visible(10.0)[1]  # both silent for ~10 s
    assert held is agent.controller.peer_refs[1]


def test_a_lost_network_holds_the_reference_inside_the_area(position_datagram):
    """Peers heard, then nothing: the reference stops where it is; it does not head for the
    centre, where every other unit alone would go too. Peers heard again: it moves on."""
    inside = CENTRE + 0.6 * RADIUS  # east of the centre, well inside the guarded area
    lost = Agent(CFG)
    before = _fly(lost, position_datagram, 0.0, 2.0, inside.real, inside.imag, peers=True)
    assert before[-1].peers_heard == 2
    during = _fly(lost, position_datagram, 2.0, 60.0, inside.real, inside.imag)
    held = [r for r in during if r.peers_heard == 0]
    # it holds from the first tick on which nothing was heard for peer_age_limit_s
    assert held and held[0].t_s == pytest.approx(1.95 + CFG.controller.peer_age_limit_s, abs=0.11)
    assert {r.z_ref for r in held} == {held[0].z_ref} and {r.v_ref for r in held} == {0j}
    assert held[0].peers_known == 2 and held[-1].peers_known == 0  # held peers, then dropped
    assert all(r.setpoint == "position" for r in held)  # it still steers its glider to the point
    # an agent that never heard a peer runs the law alone: it is pulled toward the centre
    alone = Agent(CFG)
    _fly(alone, position_datagram, 0.0, 60.0, inside.real, inside.imag)
    ref = alone.controller.z_ref
    assert not alone.controller.network_lost(59.95)  # it never had a network to lose
    assert ref is not None and abs(ref - CENTRE) < abs(held[-1].z_ref - CENTRE) - 20.0
    # peers again: normal control resumes
    after = _fly(lost, position_datagram, 60.0, 62.0, inside.real, inside.imag, peers=True)
    assert after[-1].peers_heard == 2 and after[-1].z_ref != held[-1].z_ref


def test_a_lost_network_outside_the_area_steps_in_then_holds(position_datagram):
    lost = Agent(CFG)
    _fly(lost, position_datagram, 0.0, 2.0, -800.0, 0.0, peers=True)
    during = _fly(lost, position_datagram, 2.0, 150.0, -800.0, 0.0)
    contour = CFG.areas[0].contour
    inside = contour.winding_number(np.array([r.z_ref for r in during])).astype(bool)
    assert not inside[0] and inside[-1]  # lost outside, and attraction brought it in
    first_in = int(np.argmax(inside))
    rest = {r.z_ref for r in during[first_in + 1:]}
    assert len(rest) == 1  # once inside it stopped, and stayed
    # ... just inside the edge it came through, not at the centre
    assert contour.distance_to_boundary([during[-1].z_ref])[0] < 5.0
    assert abs(during[-1].z_ref - CENTRE) > 150.0


def test_the_fallback_switch_fires_at_switch_by_s_with_no_peer_heard(position_datagram):
    agent = _agent_switching_by(20.0)
    records = _fly(agent, position_datagram, 0.0, 25.0, -800.0, 0.0)
    stages = [(r.t_s, r.stage) for r in records]
    assert all(st == Stage.COHESIVE for t, st in stages if t < 20.0)
    assert all(st == Stage.FORMATION for t, st in stages if t >= 20.0)
    assert agent.controller.switched_by == SwitchRule.FALLBACK
    switched = [r for r in records if r.switched_by]
    assert switched[0].switched_by == "fallback" and switched[0].t_s == pytest.approx(20.05)
    # the time counts from the release (the first own position), not from the clock's zero
    late = _agent_switching_by(20.0)
    records = _fly(late, position_datagram, 100.0, 125.0, -800.0, 0.0)
    assert all(r.stage == Stage.COHESIVE for r in records if r.t_s < 119.9)
    assert records[-1].stage == Stage.FORMATION
    never = _agent_switching_by(math.inf)
    assert _fly(never, position_datagram, 0.0, 60.0, -800.0, 0.0)[-1].stage == Stage.COHESIVE


def test_hearing_one_peer_in_stage_2_switches_and_the_switch_is_announced(
    position_datagram, parse_datagrams
):
    agent = Agent(CFG)
    _fly(agent, position_datagram, 0.0, 1.0, -800.0, 0.0)
    assert agent.stage == Stage.COHESIVE
    peer = AgentEndpoint(3, 3, 12.0)  # unit 3's agent, already in stage 2, heard by its heartbeat
    agent.on_swarm(peer.heartbeat(Stage.FORMATION), 1.0)
    out = agent.tick(1.05)
    assert agent.stage == Stage.FORMATION and agent.controller.switched_by == SwitchRule.HEARD
    beats = [m for m in parse_datagrams(out.to_swarm) if m.get_type() == "HEARTBEAT"]
    assert beats and beats[-1].custom_mode == Stage.FORMATION  # at once, on the change
    # latched, and in every heartbeat from then on (neighbours re-broadcast it)
    later = [agent.tick(t).to_swarm for t in np.arange(1.15, 6.0, 0.1)]
    modes = [m.custom_mode for out in later for m in parse_datagrams(out)
             if m.get_type() == "HEARTBEAT"]
    assert len(modes) >= 4 and set(modes) == {Stage.FORMATION}


def test_the_agents_switch_by_time_is_the_scenarios(small_scenario):
    default = scenario.default()
    assert CFG.switch_by_s == switch_by_s(SCN) <= 0.5 * (260 - 15) / 0.94  # at most the cap
    assert AgentConfig.from_scenario(default, 5).switch_by_s == switch_by_s(default)
    given = small_scenario(switch_by_s="42.0")
    assert AgentConfig.from_scenario(given, 0).switch_by_s == 42.0
    off = small_scenario(switch_by_s="inf")
    assert AgentConfig.from_scenario(off, 0).switch_by_s == math.inf


def test_a_held_peer_counts_for_the_switch_but_does_not_repel(position_datagram):
    """F_M keeps to the peers heard within peer_age_limit_s: a held point is where a neighbour
    was, seconds ago (docs/theory.md §17). Unit 2, 20 m off and silent for 5 s, is counted by
    ``with_held`` and not by ``without``; their references still take the same step."""
    with_held, without = Agent(CFG), Agent(CFG)
    with_held.on_swarm(position_datagram(2, -800, 20), 0.0)
    for ag in (with_held, without):
        ag.on_vehicle(position_datagram(1, -800, 0, t_ms=5000), 5.0)
        ag.on_swarm(position_datagram(3, -800, -300), 5.0)  # heard now: the network is up
    a, b = with_held.tick(5.05).record, without.tick(5.05).record
    assert (a.peers_known, a.peers_heard, b.peers_known, b.peers_heard) == (2, 1, 1, 1)
    assert a.z_ref == b.z_ref and a.v_ref == b.v_ref and a.v_ref != 0j
