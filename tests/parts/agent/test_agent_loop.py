"""The agent's I/O loop on real sockets: it ticks on its vehicle's time, against a real SITL."""

from __future__ import annotations

import time

import pytest

from swarmlink import scenario
from swarmlink.adapters.can.bus import MemoryCanNetwork
from swarmlink.adapters.contracts import SetpointKind, TickRecord
from swarmlink.adapters.mavlink.codec import Encoder, mavlink
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.parts.agent import loop as agent_loop
from swarmlink.parts.agent.config import AgentConfig
from swarmlink.parts.agent.loop import SWARM_RECEIVE_BUFFER_BYTES, AgentLoop
from swarmlink.parts.agent.node import Agent
from swarmlink.parts.clock import FollowClock, StepClock, WallClock
from swarmlink.run.build import release_states
from swarmlink.testing.mavlink import WAIT_S

SCN = scenario.default().with_overrides(units=2)


def test_the_loop_ticks_on_its_vehicles_time_then_holds_when_it_falls_silent(swarmlink_sitl):
    sitl = swarmlink_sitl(lockstep=True, release=release_states(SCN)[0])
    port, gcs = sitl.address[1], sitl.station
    records: list[TickRecord] = []
    base = WallClock(1.0)
    loop = AgentLoop(Agent(AgentConfig.from_scenario(SCN, 0)), UdpTransport(),
                     ("127.0.0.1", port), UdpTransport(), None, None, FollowClock(base),
                     records.append)
    try:
        end = time.monotonic() + WAIT_S
        while not loop.agent.endpoint.vehicle_parser.accepted and time.monotonic() < end:
            loop.poll()  # its hello makes the vehicle stream to it
            gcs.step_to(0.0)
            loop.wait(0.05)
        wall0 = time.monotonic()
        for k in range(1, 31):  # the vehicle's time moves only when stepped: 0.1 s at a time
            gcs.step_to(0.1 * k)
            end = time.monotonic() + WAIT_S
            while _own_ms(loop) < 100 * k and time.monotonic() < end:
                loop.wait(0.02)
                loop.poll()
            time.sleep(0.05)  # the wall goes slower than the vehicle's 0.1 s a step
            loop.poll()
        wall_s = time.monotonic() - wall0
        t_last = _own_ms(loop) / 1000.0
        assert t_last == pytest.approx(3.0, abs=1e-9)
        flown = [r for r in records if r.setpoint == SetpointKind.POSITION]
        # a tick per 0.1 s of the vehicle's time, however long the wall took (never the wall's rate)
        assert len(flown) >= 29 and flown[-1].t_s <= t_last + 0.1, (len(flown), wall_s)
        # the vehicle falls silent: the clock runs on (wall × 1), the agent holds, then stops
        silent_end = time.monotonic() + 8.0
        while time.monotonic() < silent_end and records[-1].setpoint != SetpointKind.NONE:
            loop.wait(min(loop.poll(), 0.05))
        kinds = [r.setpoint for r in records if r.t_s > t_last]
        assert SetpointKind.HOLD in kinds and kinds[-1] == SetpointKind.NONE
    finally:
        loop.close()


def _own_ms(loop: AgentLoop) -> int:
    return -1 if loop.agent.own is None else loop.agent.own.time_boot_ms


def test_a_dead_bus_does_not_stop_the_controller(position_datagram):
    """The radio's position just stops going out; the setpoints keep coming."""
    clock = StepClock()
    bus = MemoryCanNetwork().bus()
    vehicle, swarm = UdpTransport(), UdpTransport()
    with UdpTransport() as fake_vehicle:
        loop = AgentLoop(Agent(AgentConfig.from_scenario(SCN, 0)), vehicle,
                         fake_vehicle.local_address, swarm, None, bus, FollowClock(clock))
        bus.shutdown()  # the bus server went away
        for k in range(1, 6):
            clock.advance(0.1)
            fake_vehicle.send(position_datagram(1, -800.0, 0.0, t_ms=100 * k), vehicle.local_address)
            vehicle.wait(1.0)
            loop.poll()
        assert loop.bus is None and loop.agent.own is not None
        assert loop.agent.endpoint.last_setpoint is not None
    loop.close()


def test_the_swarms_datagrams_wait_for_the_next_poll_and_none_is_lost(position_datagram,
                                                                      monkeypatch):
    """Between polls the loop blocks on its vehicle alone: a peer's datagram does not end the
    wait, the vehicle's does; the peers' datagrams that came meanwhile are all read by the polls
    that follow, none dropped, the next poll at once while one leaves some behind. Each poll
    reads at most MAX_DRAIN of them (64 here, so that more than one poll reads 200, which even a
    208 kB buffer capped by net.core.rmem_max holds)."""
    monkeypatch.setattr(agent_loop, "MAX_DRAIN", 64)
    clock = StepClock()
    vehicle, swarm = UdpTransport(), UdpTransport(receive_buffer_bytes=SWARM_RECEIVE_BUFFER_BYTES)
    with UdpTransport() as fake_vehicle, UdpTransport() as hub:
        loop = AgentLoop(Agent(AgentConfig.from_scenario(SCN, 0)), vehicle,
                         fake_vehicle.local_address, swarm, hub.local_address, None,
                         FollowClock(clock))
        hub.send(position_datagram(2, -700.0, 0.0, t_ms=0), swarm.local_address)
        t0 = time.monotonic()
        loop.wait(0.5)
        assert time.monotonic() - t0 >= 0.4  # the peer's datagram waits in its socket
        fake_vehicle.send(position_datagram(1, -800.0, 0.0, t_ms=100), vehicle.local_address)
        t0 = time.monotonic()
        loop.wait(WAIT_S)
        assert time.monotonic() - t0 < WAIT_S / 2  # the vehicle's ends the wait
        sent = 200
        for k in range(1, sent):
            hub.send(position_datagram(2, -700.0 + k, 0.0, t_ms=100 * k), swarm.local_address)
        parser = loop.agent.endpoint.swarm_parser
        end = time.monotonic() + WAIT_S
        waits = []  # what each poll says to wait: nothing while a full drain left more behind
        while parser.accepted < sent and time.monotonic() < end:
            waits.append(loop.poll())
        assert parser.accepted == sent and parser.rejected == 0
        assert len(waits) == 4 and waits[:3] == [0.0] * 3 and waits[3] > 0.0  # 64, 64, 64, 8
        assert loop.agent.controller.peers[1].time_boot_ms == 100 * (sent - 1)  # the last one
    loop.close()


def test_forged_vehicle_messages_from_another_address_are_dropped_and_counted(position_datagram):
    """A forger with the unit's system id cannot land it (EXTENDED_SYS_STATE ON_GROUND) nor
    freeze its clock (a position 4·10⁶ ms ahead): only the vehicle's address speaks for it."""
    clock = StepClock()
    with UdpTransport() as vehicle, UdpTransport() as forger:
        loop = AgentLoop(Agent(AgentConfig.from_scenario(SCN, 0)), UdpTransport(),
                         vehicle.local_address, UdpTransport(), None, None, FollowClock(clock))
        me = loop.vehicle.local_address
        vehicle.send(position_datagram(1, -800.0, 0.0, t_ms=100), me)
        landed = mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_ON_GROUND)
        forger.send(Encoder(1, 1).pack(landed), me)
        forger.send(position_datagram(1, 0.0, 0.0, t_ms=4_000_000), me)
        end = time.monotonic() + WAIT_S
        while loop.vehicle_foreign < 2 and time.monotonic() < end:
            loop.vehicle.wait(0.2)
            loop.poll()
        assert loop.vehicle_foreign == 2 and loop.rejections()["vehicle_foreign"] == 2
        assert not loop.agent.controller.landed
        assert loop.agent.own is not None and loop.agent.own.time_boot_ms == 100
    loop.close()


@pytest.mark.parametrize("orbit_m, final_glide, guard_m", [(50.0, 0, 55.0), (50.0, 1, 15.0)])
def test_the_guard_follows_how_its_vehicle_says_it_lands(swarmlink_sitl, orbit_m, final_glide,
                                                          guard_m):
    """guard_m = "auto": the agent asks its vehicle for ORBIT_RADIUS_M and FINAL_GLIDE over the
    parameter protocol. Circling down it may land anywhere on its orbit: inset by the orbit +
    5 m; gliding onto its point, 15 m, the scenario's estimate for our SITL (docs/theory.md §17)."""
    sitl = swarmlink_sitl(lockstep=True, release=release_states(SCN)[0],
                          args=("--param", f"ORBIT_RADIUS_M={orbit_m}",
                                "--param", f"FINAL_GLIDE={final_glide}"))
    loop = AgentLoop(Agent(AgentConfig.from_scenario(SCN, 0)), UdpTransport(),
                     ("127.0.0.1", sitl.address[1]), UdpTransport(), None, None,
                     FollowClock(WallClock(1.0)))
    assert loop.agent.cfg.controller.guard_m == 15.0 and loop.agent.endpoint.pending_params
    try:
        end = time.monotonic() + WAIT_S
        k = 0
        while loop.agent.endpoint.pending_params and time.monotonic() < end:
            sitl.station.step_to(0.1 * k)
            k += 1
            loop.wait(0.05)
            loop.poll()
        assert not loop.agent.endpoint.pending_params  # answered
    finally:
        loop.close()
    cfg = loop.agent.cfg
    assert cfg.controller.guard_m == guard_m
    guarded = AgentConfig.from_scenario(SCN, 0).with_guard(guard_m)
    assert cfg.areas[0].circle == guarded.areas[0].circle  # the stage-1 circle of that inset
    assert loop.agent.controller.form.areas[0].circle == guarded.areas[0].circle
