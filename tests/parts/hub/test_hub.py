"""The swarm hub as a sans-I/O object on real MAVLink bytes and real CAN frames, and its loop on a
real UDP socket."""

import numpy as np
import pytest
from can import Message

from swarmlink import scenario
from swarmlink.adapters.can import encode
from swarmlink.parts.hub.relay import HubConfig, SwarmHub

FRAME = scenario.default().origin


def test_hub_relays_only_over_links_the_medium_delivered(position_datagram, rssi_frame):
    hub = SwarmHub(HubConfig(n_units=3, frame=FRAME))
    pkt = position_datagram(1, 0, 0)
    assert hub.on_datagram(0, pkt, 0.0) == []  # no RSSI verdict yet: no link
    hub.on_can(rssi_frame(1, 2, True), 1.0)
    hub.on_can(rssi_frame(1, 3, False), 1.0)
    assert hub.on_datagram(0, pkt, 1.5) == [1]
    assert hub.on_datagram(0, pkt, 5.0) == []  # the verdict is older than 3 s
    assert hub.delivered[0, 1] == 1 and hub.dropped[0, 2] == 3 and hub.dropped[0, 1] == 2
    hub.on_can(encode("RADIO_POSITION", 1, x_m=0.0, y_m=0.0, z_m=0.0), 1.0)  # other frames: ignored
    hub.on_can(Message(arbitration_id=0x1FFFFFFF, data=b"\x00" * 3, is_extended_id=True), 1.0)
    assert hub.bad_frames == 1
    assert 0 < hub.counters().packet_delivery_ratio < 1


def test_hub_range_and_loss(position_datagram):
    hub = SwarmHub(HubConfig(n_units=3, frame=FRAME, range_m=100.0, packet_loss=0.5, use_radio=False, seed=3))
    hub.on_datagram(1, position_datagram(2, 50, 0), 0.0)
    hub.on_datagram(2, position_datagram(3, 500, 0), 0.0)
    for k in range(400):
        hub.on_datagram(0, position_datagram(1, 0, 0), float(k))
    assert hub.delivered[0, 2] == 0  # 500 m away: out of range
    assert 150 < hub.delivered[0, 1] < 250  # half of 400 lost on the link in range
    with pytest.raises(ValueError, match="packet_loss"):
        HubConfig(n_units=3, frame=FRAME, packet_loss=1.0)
    assert np.all(np.diag(hub.delivered) == 0)


