"""The controller daemon and the swarm hub as sans-I/O objects: real MAVLink bytes, real CAN frames."""

import math
import random

import numpy as np
import pytest

from swarmlink import scenario
from swarmlink.adapters.can import MEDIUM_NODE_ID, encode
from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.agent import COMP_AGENT, Agent
from swarmlink.hub import HubConfig, SwarmHub
from swarmlink.swarm import agent_config

M = mavlink
SCN = scenario.default().with_overrides(units=3)
FRAME = SCN.origin


def position(sysid: int, east_m: float, north_m: float, alt_m: float = 150.0, t_ms: int = 0) -> bytes:
    lat, lon, _ = FRAME.to_geodetic(east_m, north_m, 0.0)
    msg = M.MAVLink_global_position_int_message(t_ms, round(float(lat) * 1e7), round(float(lon) * 1e7),
                                                0, round(alt_m * 1000), 1000, 0, 0, 0)
    return Encoder(sysid, 1).pack(msg)


def parse(datagrams: list[bytes]) -> list:
    p = DatagramParser()
    return [m for d in datagrams for m in p.feed(d)]


@pytest.fixture
def agent() -> Agent:
    return Agent(agent_config(SCN, 0, SCN.formation_areas()))


def test_position_mode_sends_a_position_only_global_target(agent: Agent):
    agent.on_vehicle(position(1, -800, 0), 0.0)
    out = agent.tick(0.1)
    msgs = parse(out.to_vehicle)
    sp = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"]
    assert len(sp) == 1 and sp[0].type_mask == 0b0000_1111_1111_1000
    assert sp[0].target_system == 1 and sp[0].coordinate_frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    # the first tick also asks for the airspeed and drops the ATTITUDE stream, until ACKed
    cmds = {m.command for m in msgs if m.get_type() == "COMMAND_LONG"}
    assert cmds == {M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_SET_MESSAGE_INTERVAL}
    ack = Encoder(1, 1).pack(M.MAVLink_command_ack_message(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED,
                                                            0, 0, 1, COMP_AGENT))
    agent.on_vehicle(ack, 0.5)
    agent.on_vehicle(position(1, -799, 0), 1.1)
    later = parse(agent.tick(1.2).to_vehicle)
    assert {m.command for m in later if m.get_type() == "COMMAND_LONG"} == {M.MAV_CMD_SET_MESSAGE_INTERVAL}


@pytest.mark.parametrize("output,kind", [("velocity", "SET_POSITION_TARGET_GLOBAL_INT"),
                                         ("attitude", "SET_ATTITUDE_TARGET")])
def test_other_output_modes(output: str, kind: str):
    import dataclasses

    cfg = dataclasses.replace(agent_config(SCN, 0, SCN.formation_areas()), output=output)
    a = Agent(cfg)
    a.on_vehicle(position(1, -800, 0), 0.0)
    (sp,) = [m for m in parse(a.tick(0.1).to_vehicle) if m.get_type() == kind]
    if output == "velocity":
        assert sp.type_mask == 0b0000_1111_1100_0111
        assert math.hypot(sp.vx, sp.vy) == pytest.approx(SCN.units.airspeed_m_s)
        assert sp.vy > 0  # the area is east of the release: fly east
    else:
        assert abs(sp.q[0] ** 2 + sp.q[1] ** 2 + sp.q[2] ** 2 + sp.q[3] ** 2 - 1) < 1e-6


def test_stale_own_position_holds_then_stops(agent: Agent):
    agent.on_vehicle(position(1, -800, 0), 0.0)
    first = agent.tick(0.1)
    z_ref = agent.z_ref
    hold = agent.tick(0.1 + 1.5)  # own fix 1.6 s old: > own_stale_s
    assert hold.record.setpoint == "hold" and agent.z_ref == z_ref  # the reference stopped
    assert first.to_vehicle[-1] in hold.to_vehicle  # the last setpoint is repeated
    gone = agent.tick(0.1 + 6.0)  # > failsafe_s
    assert gone.record.setpoint == "none"
    assert not [m for m in parse(gone.to_vehicle) if m.get_type().startswith("SET_")]


def test_a_late_tick_moves_the_reference_by_the_sim_time_it_covers():
    """A loaded process ticks late: its reference must cover the elapsed sim time (up to the cap),
    or sitl mode's dynamics would depend on the machine."""
    on_time, late = (Agent(agent_config(SCN, 0, SCN.formation_areas())) for _ in range(2))
    for ag in (on_time, late):
        ag.on_vehicle(position(1, -800, 0), 0.0)
        ag.tick(0.1)
    start = on_time.z_ref
    assert late.z_ref == start
    on_time.tick(0.2)
    late.tick(0.4)  # three periods late
    step_on_time, step_late = abs(on_time.z_ref - start), abs(late.z_ref - start)
    assert step_on_time > 0 and step_late > 2.5 * step_on_time
    # the catch-up is capped (MAX_CATCHUP periods), and a hold does not catch up afterwards
    assert late._reference_dt(10.0) == pytest.approx(5 * late.cfg.dt_s)
    assert late._reference_dt(10.1) == late.cfg.dt_s
    # lateness is not time: a second tick at the same instant, or a short one, covers what passed
    assert late._reference_dt(10.1) == 0.0
    assert late._reference_dt(10.14) == pytest.approx(0.04)


def test_peers_come_only_through_the_swarm_and_age_out(agent: Agent):
    agent.on_vehicle(position(1, -800, 0), 0.0)
    agent.on_swarm(position(2, -800, 60), 0.0)
    agent.on_swarm(position(3, -800, -60), 0.0)
    assert agent.tick(0.1).record.peers_known == 2
    agent.on_vehicle(position(1, -790, 0), 2.0)
    agent.on_swarm(position(2, -790, 60), 2.0)
    assert agent.tick(3.5).record.peers_known == 1  # unit 3 unheard for 3.5 s > 3 s


def test_a_peer_counts_with_its_reference_point_when_its_agent_is_heard(agent: Agent):
    other = Agent(agent_config(SCN, 1, SCN.formation_areas()))
    other.on_vehicle(position(2, -800, 60), 0.0)
    swarm = other.tick(0.1).to_swarm  # its heartbeat and its reference point
    kinds = {m.get_type() for m in parse(swarm)}
    assert {"HEARTBEAT", "POSITION_TARGET_GLOBAL_INT"} <= kinds
    agent.on_vehicle(position(1, -800, 0), 0.0)
    agent.on_swarm(position(2, -700, 300), 0.0)  # where unit 1's glider is, circling
    for data in swarm:
        agent.on_swarm(data, 0.1)
    seen = agent._visible(0.2)
    assert list(seen) == [1] and seen[1] is agent.peer_refs[1]
    z = agent._local([seen[1]])[0]
    assert abs(z - (-800 + 60j)) < 1.0  # the reference (its release point), not the glider


def test_garbage_from_the_network_is_counted_never_raised(agent: Agent):
    rng = random.Random(5)
    for _ in range(2000):
        agent.on_swarm(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))), 0.0)
        agent.on_vehicle(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))), 0.0)
    assert agent.swarm_parser.rejected > 1000 and agent.vehicle_parser.rejected > 1000
    agent.on_swarm(position(200, 0, 0), 0.0)  # a system id that is not one of ours
    assert agent.rejected_peer_msgs >= 1 and not agent.peers


def rssi(tx: int, rx: int, delivered: bool):
    return encode("RADIO_RSSI", MEDIUM_NODE_ID, receiver=rx, transmitter=tx, seq=1, kind="data",
                  delivered="delivered" if delivered else "lost", lqi=100, rssi_dbm=-70.0, cir_db=10.0)


def test_hub_relays_only_over_links_the_medium_delivered():
    hub = SwarmHub(HubConfig(n_units=3, frame=FRAME))
    pkt = position(1, 0, 0)
    assert hub.on_datagram(0, pkt, 0.0) == []  # no RSSI verdict yet: no link
    hub.on_can(rssi(1, 2, True), 1.0)
    hub.on_can(rssi(1, 3, False), 1.0)
    assert [d for d, _ in hub.on_datagram(0, pkt, 1.5)] == [1]
    assert [d for d, _ in hub.on_datagram(0, pkt, 5.0)] == []  # the verdict is older than 3 s
    assert hub.delivered[0, 1] == 1 and hub.dropped[0, 2] == 3 and hub.dropped[0, 1] == 2
    hub.on_can(encode("RADIO_POSITION", 1, x_m=0.0, y_m=0.0, z_m=0.0), 1.0)  # other frames: ignored
    from can import Message

    hub.on_can(Message(arbitration_id=0x1FFFFFFF, data=b"\x00" * 3, is_extended_id=True), 1.0)
    assert hub.bad_frames == 1
    assert 0 < hub.packet_delivery_ratio < 1


def test_hub_range_and_loss():
    hub = SwarmHub(HubConfig(n_units=3, frame=FRAME, range_m=100.0, packet_loss=0.5, use_radio=False, seed=3))
    hub.on_datagram(1, position(2, 50, 0), 0.0)
    hub.on_datagram(2, position(3, 500, 0), 0.0)
    for k in range(400):
        hub.on_datagram(0, position(1, 0, 0), float(k))
    assert hub.delivered[0, 2] == 0  # 500 m away: out of range
    assert 150 < hub.delivered[0, 1] < 250  # half of 400 lost on the link in range
    with pytest.raises(ValueError, match="packet_loss"):
        HubConfig(n_units=3, frame=FRAME, packet_loss=1.0)
    assert np.all(np.diag(hub.delivered) == 0)


def test_landed_is_the_vehicles_word_not_a_height(agent: Agent):
    """A glider floats in ground effect below 0.5 m; the agent steers until the vehicle says
    EXTENDED_SYS_STATE landed_state ON_GROUND (it used to stop at 0.5 m and the glider flew off)."""
    agent.on_vehicle(position(1, -800, 0, alt_m=0.3), 0.0)
    assert agent.tick(0.1).record.setpoint == "position"
    landed = M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_ON_GROUND)
    agent.on_vehicle(Encoder(1, 1).pack(landed), 0.15)
    agent.on_vehicle(position(1, -800, 0, alt_m=0.0), 0.15)
    assert agent.tick(0.2).record.setpoint == "none"
