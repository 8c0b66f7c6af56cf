"""Worked example 1 (docs/testing.md): your own CAN node against emulated MicaZ radios.

The node under test is a link watchdog: it listens to RADIO_RSSI, and when a packet reaches its
receiver weaker than ``WEAK_DBM`` it answers with RADIO_CONFIG, putting the transmitter on fixed
full power. In real life it would be firmware on the bus; here it is a thread with its own bus
client, and every frame it reads and sends crosses the real bus server.
"""

from __future__ import annotations

import threading

import can
import cantools

from swarmlink.testing.bus import assert_frames

WATCHDOG_ID = 120  # our node's id on the bus (the radios are 1 and 2)
WEAK_DBM = -85.0


def link_watchdog(bus: can.BusABC, db: cantools.database.Database, stop: threading.Event) -> None:
    """The node under test: RADIO_RSSI in, RADIO_CONFIG out (frame ids carry the source node)."""
    rssi = db.get_message_by_name("RADIO_RSSI")
    config = db.get_message_by_name("RADIO_CONFIG")
    told: set[int] = set()
    while not stop.is_set():
        msg = bus.recv(timeout=0.1)
        if msg is None or msg.arbitration_id & ~0x7F != rssi.frame_id & ~0x7F:
            continue
        f = rssi.decode(msg.data)
        tx = int(f["transmitter"])
        if f["delivered"] == "delivered" and f["rssi_dbm"] < WEAK_DBM and tx not in told:
            told.add(tx)
            data = config.encode({"target": tx, "law": "fixed", "role": "peer", "server": 0,
                                  "pa_level": 31, "r_t_dbm": -75.0, "period_ms": 50})
            bus.send(can.Message(arbitration_id=config.frame_id | WATCHDOG_ID, data=data,
                                 is_extended_id=True))


def test_watchdog_puts_a_radio_that_moved_away_on_full_power(
    swarmlink_can_bus, swarmlink_can_db, swarmlink_radios
):
    # two mesh peers 2 m apart running the thesis' all-to-all law toward −75 dBm
    radios = swarmlink_radios(2, law="all_to_all", positions_m=[(0, 0, 0), (2, 0, 0)], r_t_dbm=-75.0)
    watch = swarmlink_can_bus.open(receive=("RADIO_TX", "RADIO_CONFIG"))
    stop = threading.Event()
    node = threading.Thread(target=link_watchdog,
                            args=(swarmlink_can_bus.open(receive=("RADIO_RSSI",)), swarmlink_can_db, stop))
    node.start()
    try:
        # close by, the law turns node 2's power down: nothing for the watchdog to do
        assert_frames(watch, "RADIO_TX", within_s=10, count=1,
                      where=lambda f: f.node_id == 2 and f["pa_level"] < 31)
        radios.move(2, 40.0, 0.0, 0.0)  # 40 m away: even at full power about −91 dBm
        cfg = assert_frames(watch, "RADIO_CONFIG", within_s=10, where=lambda f: f["target"] == 2)
        assert cfg[0].node_id == WATCHDOG_ID
        # the radio obeys: fixed law at PA_LEVEL 31 in its next packets
        assert_frames(watch, "RADIO_TX", within_s=10, count=3,
                      where=lambda f: f.node_id == 2 and f["law"] == "fixed" and f["pa_level"] == 31)
    finally:
        stop.set()
        node.join(5)
    radios.check()
