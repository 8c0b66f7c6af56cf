"""MAVLink 2 signing: what a key-holding parser takes and what it refuses, and a real signed link
to a SITL process with a forger beside it."""

from __future__ import annotations

import hashlib
import json
import time

import pytest

from swarmlink.adapters.mavlink.codec import Datagram, DatagramParser, Encoder, Signing, mavlink
from swarmlink.adapters.mavlink.messages import POSITION_ONLY
from swarmlink.adapters.mavlink.transport import MemoryHub, UdpTransport
from swarmlink.errors import ParameterError

M = mavlink
KEY = Signing.from_passphrase("swarm-key")
HEARTBEAT = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def test_the_key_is_mavproxys_sha256_of_the_passphrase_and_never_printed():
    assert KEY.key == hashlib.sha256(b"swarm-key").digest()
    assert KEY.key.hex() not in repr(KEY) and "32 bytes" in repr(KEY)
    with pytest.raises(ParameterError):
        Signing(b"short")


def test_a_keyed_parser_takes_only_packets_signed_with_its_key_once():
    parser = DatagramParser(KEY)
    signed = Encoder(7, 1, KEY).pack(HEARTBEAT)
    assert signed[2] & M.MAVLINK_IFLAG_SIGNED and len(signed) == len(Encoder(7, 1).pack(HEARTBEAT)) + 13
    assert [m.get_type() for m in parser.feed(signed)] == ["HEARTBEAT"]
    assert parser.feed(Encoder(7, 1).pack(HEARTBEAT)) == []  # unsigned
    assert parser.feed(Encoder(7, 1, Signing.from_passphrase("guess")).pack(HEARTBEAT)) == []
    assert parser.feed(signed) == []  # the same packet again: a replay
    assert parser.bad_signatures == 3 and parser.rejected == 3 and parser.accepted == 1
    assert parser.last_error == "Invalid signature"
    # a parser without a key still reads signed packets (signing is optional in MAVLink 2)
    assert [m.get_type() for m in DatagramParser().feed(signed)] == ["HEARTBEAT"]


def _global_target(sysid: int, lat_e7: int, lon_e7: int) -> M.MAVLink_message:
    return M.MAVLink_set_position_target_global_int_message(
        0, sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY, lat_e7, lon_e7, 100.0,
        0, 0, 0, 0, 0, 0, 0, 0)


def test_a_signed_sitl_obeys_its_station_and_counts_the_forgers(swarmlink_sitl, tmp_path):
    counters = tmp_path / "sitl.json"
    sitl = swarmlink_sitl(speedup=4, signing_passphrase="swarm-key",
                          args=["--counters", counters])
    st = sitl.station
    gp = st.wait_message("GLOBAL_POSITION_INT")  # its stream verifies under our key
    assert st.conn.mav.signing.goodsig_count > 0
    ack = st.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED  # a signed command is obeyed
    with UdpTransport() as forger:
        for enc in (Encoder(255, 190), Encoder(255, 190, Signing.from_passphrase("guess"))):
            for _ in range(20):  # a setpoint far away and a command, unsigned or badly signed
                forger.send(enc.pack(_global_target(1, gp.lat + 100_000, gp.lon)), sitl.address)
                forger.send(enc.pack(M.MAVLink_command_long_message(
                    1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION,
                    0, 0, 0, 0, 0, 0)), sitl.address)
        forger.wait(1.0)
        assert forger.drain(100) == []  # no ACK, no stream: it never became a peer
    time.sleep(0.5)
    sitl.close()
    rejected = json.loads(counters.read_text())["rejected"]
    assert rejected["bad_signature"] == 80 and rejected["setpoints"] == 0


def test_a_datagram_on_an_in_memory_link_is_parsed_once_but_not_past_a_signature_check():
    hub = MemoryHub()
    a, b, c = (hub.transport(x) for x in "abc")
    junk_and_heartbeat = b"\x00\x01junk" + Encoder(7, 1).pack(HEARTBEAT)
    a.send(junk_and_heartbeat, "b")
    a.send(junk_and_heartbeat, "c")
    (got_b, _), (got_c, _) = b.drain(1)[0], c.drain(1)[0]
    assert isinstance(got_b, Datagram) and got_b is got_c  # one object to both ends
    pb, pc = DatagramParser(), DatagramParser()
    (msg_b,), (msg_c,) = pb.feed(got_b), pc.feed(got_c)
    assert msg_b is msg_c  # decoded once, shared
    assert (pb.accepted, pb.rejected) == (pc.accepted, pc.rejected) == (1, 1)  # each counts
    # signed: the second parser of one signed datagram must not take the first's word for it
    signed = Encoder(7, 1, KEY).pack(HEARTBEAT)
    a.send(signed, "b")
    a.send(signed, "b")
    first, again = (d for d, _ in b.drain(2))
    keyed = DatagramParser(KEY)
    assert len(keyed.feed(first)) == 1 and keyed.feed(again) == []  # a replay, caught
    assert keyed.bad_signatures == 1
