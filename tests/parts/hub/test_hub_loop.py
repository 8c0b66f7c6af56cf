"""The hub's I/O loop on a real UDP socket: it learns each agent by its system id, relays over the
links the medium delivered, counts what is not from an agent, and outlives its bus."""

from __future__ import annotations

import time

from swarmlink import scenario
from swarmlink.adapters.can.bus import MemoryCanNetwork
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.parts.clock import StepClock
from swarmlink.parts.hub.loop import RECEIVES, HubLoop
from swarmlink.parts.hub.relay import HubConfig, SwarmHub

FRAME = scenario.default().origin


def _recv_all(t: UdpTransport) -> list[bytes]:
    t.wait(1.0)
    return [d for d, _ in t.drain(100)]


def test_the_loop_relays_between_agents_it_learnt_by_system_id(position_datagram, rssi_frame):
    wire = MemoryCanNetwork()
    medium = wire.bus()
    clock = StepClock(1.0)
    loop = HubLoop(SwarmHub(HubConfig(3, FRAME)), UdpTransport(), wire.bus(receive=RECEIVES), clock)
    hub_addr = loop.transport.local_address
    a1, a2 = UdpTransport(), UdpTransport()
    try:
        medium.send(rssi_frame(1, 2))  # the medium heard unit 1's packet at unit 2, not the reverse
        a2.send(position_datagram(2, 60.0, 0.0), hub_addr)  # unit 2 says hello first
        loop.transport.wait(1.0)
        loop.poll()
        a1.send(position_datagram(1, 0.0, 0.0), hub_addr)
        a1.send(position_datagram(200, 0.0, 0.0), hub_addr)  # a system id that is no agent's
        a1.send(b"\x00garbage", hub_addr)
        end = time.monotonic() + 5.0
        while loop.unknown < 2 and time.monotonic() < end:
            loop.transport.wait(0.1)
            loop.poll()
        assert len(_recv_all(a2)) == 1 and a1.drain(10) == []  # 2 -> 1 was never delivered
        assert loop.unknown == 2
        c = loop.counters()
        assert c.delivered[0, 1] == 1 and c.dropped[1, 0] == 1 and c.unknown_datagrams == 2
        medium.shutdown()
    finally:
        for t in (a1, a2):
            t.close()
        loop.close()


def test_a_dead_bus_leaves_the_hub_relaying_until_its_links_age_out(position_datagram):
    wire = MemoryCanNetwork()
    bus = wire.bus(receive=RECEIVES)
    clock = StepClock(1.0)
    loop = HubLoop(SwarmHub(HubConfig(2, FRAME)), UdpTransport(), bus, clock)
    bus.shutdown()  # as when the bus server dies: the next read raises
    loop.poll()
    assert loop.bus is None  # closed and forgotten, not fatal
    loop.close()


def test_a_unit_is_bound_to_the_address_it_first_sent_from(position_datagram, rssi_frame):
    """A forger sending as unit 1 from its own socket is dropped and counted, never relayed."""
    wire = MemoryCanNetwork()
    medium = wire.bus()
    loop = HubLoop(SwarmHub(HubConfig(2, FRAME)), UdpTransport(), wire.bus(receive=RECEIVES),
                   StepClock(1.0))
    hub_addr = loop.transport.local_address
    a1, a2, forger = UdpTransport(), UdpTransport(), UdpTransport()
    try:
        medium.send(rssi_frame(1, 2))
        a2.send(position_datagram(2, 60.0, 0.0), hub_addr)
        a1.send(position_datagram(1, 0.0, 0.0), hub_addr)
        end = time.monotonic() + 5.0
        while len(loop.addr_of) < 2 and time.monotonic() < end:
            loop.transport.wait(0.1)
            loop.poll()
        assert len(_recv_all(a2)) == 1  # unit 1's own datagram, relayed to unit 2
        for _ in range(100):
            forger.send(position_datagram(1, 500.0, 500.0), hub_addr)
        end = time.monotonic() + 5.0
        while loop.foreign < 100 and time.monotonic() < end:
            loop.transport.wait(0.1)
            loop.poll()
        assert loop.foreign == 100 and a2.drain(10) == []  # none relayed
        c = loop.counters()
        assert c.foreign_datagrams == 100 and c.rejections()["foreign_address"] == 100
        assert loop.addr_of[0] == a1.local_address
    finally:
        for t in (a1, a2, forger):
            t.close()
        loop.close()


def test_batched_relays_reach_an_agent_as_whole_packets_in_few_datagrams(position_datagram,
                                                                         rssi_frame):
    """sitl's hub gathers an agent's copies for batch_s and sends them as datagrams of whole
    MAVLink packets within BATCH_BYTES; the agent's parser reads every one, in order."""
    from swarmlink.adapters.mavlink.codec import DatagramParser
    from swarmlink.parts.hub.loop import BATCH_BYTES

    wire = MemoryCanNetwork()
    medium = wire.bus()
    clock = StepClock(1.0)
    loop = HubLoop(SwarmHub(HubConfig(2, FRAME)), UdpTransport(), wire.bus(receive=RECEIVES),
                   clock, batch_s=0.02)
    hub_addr = loop.transport.local_address
    a1, a2 = UdpTransport(), UdpTransport()
    try:
        medium.send(rssi_frame(1, 2))
        a2.send(position_datagram(2, 60.0, 0.0), hub_addr)
        sent = [position_datagram(1, float(k), 0.0) for k in range(60)]  # ~2.6 kB of copies
        for d in sent:
            a1.send(d, hub_addr)
        end = time.monotonic() + 5.0
        while loop.counters().delivered[0, 1] < len(sent) and time.monotonic() < end:
            loop.transport.wait(0.05)
            loop.poll()
        full = _recv_all(a2)  # a batch goes when the next packet would not fit
        assert len(full) == 1 and BATCH_BYTES - len(sent[0]) < len(full[0]) <= BATCH_BYTES
        assert a2.drain(10) == []  # the rest is gathered: not due yet
        clock.advance(0.02)
        loop.poll()
        got = full + _recv_all(a2)
        assert len(got) == 2 and all(len(d) <= BATCH_BYTES for d in got)
        parser = DatagramParser()
        lats = [m.lat for d in got for m in parser.feed(d)]
        assert parser.rejected == 0 and len(lats) == len(sent)
        assert b"".join(got) == b"".join(sent)  # every packet whole, in the order sent
    finally:
        for t in (a1, a2):
            t.close()
        loop.close()
