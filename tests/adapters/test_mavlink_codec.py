"""The never-raising MAVLink 2 datagram codec on pymavlink's generated common dialect."""

from __future__ import annotations

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmlink.adapters.mavlink.codec import MAVLINK_V2_MAGIC, DatagramParser, Encoder, mavlink
from swarmlink.errors import ParameterError


def heartbeat() -> mavlink.MAVLink_message:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, 0, 15, 4, 3)


def test_encoder_packs_mavlink2_with_our_ids_and_advancing_sequence() -> None:
    enc = Encoder(7, 1)
    a, b = enc.pack(heartbeat()), enc.pack(heartbeat())
    # MAVLink 2 header: magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes LE)
    assert a[0] == MAVLINK_V2_MAGIC and a[5] == 7 and a[6] == 1
    assert a[7:10] == bytes([0, 0, 0])  # HEARTBEAT is message 0
    assert (a[4], b[4]) == (0, 1)
    assert enc.packets == 2


@pytest.mark.parametrize("ids", [(0, 1), (256, 1), (1, -1), (1, 256)])
def test_encoder_rejects_out_of_range_ids(ids: tuple[int, int]) -> None:
    with pytest.raises(ParameterError):
        Encoder(*ids)


def test_round_trip_keeps_every_field() -> None:
    enc, parser = Encoder(3, 1), DatagramParser()
    msg = mavlink.MAVLink_global_position_int_message(
        123456, 473977420, 85455940, 788000, 300000, -413, 655, 12, 12185)
    (got,) = parser.feed(enc.pack(msg))
    assert got.get_type() == "GLOBAL_POSITION_INT"
    assert (got.lat, got.lon, got.alt, got.relative_alt) == (473977420, 85455940, 788000, 300000)
    assert (got.vx, got.vy, got.vz, got.hdg, got.time_boot_ms) == (-413, 655, 12, 12185, 123456)
    assert got.get_srcSystem() == 3
    assert (parser.accepted, parser.rejected) == (1, 0)


def test_several_packets_in_one_datagram_all_decode() -> None:
    enc, parser = Encoder(1, 1), DatagramParser()
    data = b"".join(enc.pack(heartbeat()) for _ in range(5))
    assert len(parser.feed(data)) == 5


def flip_crc(packet: bytes) -> bytes:
    """The same packet with its last (CRC) byte changed."""
    return packet[:-1] + bytes([packet[-1] ^ 0x5A])


BAD_DATAGRAMS = [
    pytest.param(lambda p: flip_crc(p), id="bad-crc"),
    pytest.param(lambda p: p[: len(p) // 2], id="truncated"),
    pytest.param(lambda p: b"\x00\x01\x02garbage" * 3, id="junk-without-magic"),
    pytest.param(lambda p: bytes([MAVLINK_V2_MAGIC]), id="lone-magic-byte"),
    pytest.param(lambda p: p[:2] + b"\xff" + p[3:], id="unknown-incompat-flag"),
    pytest.param(lambda p: p[:7] + b"\x39\x30\x00" + p[10:], id="unknown-message-id"),
]


@pytest.mark.parametrize("corrupt", BAD_DATAGRAMS)
def test_bad_datagrams_are_counted_and_the_next_good_one_still_decodes(corrupt) -> None:
    enc, parser = Encoder(1, 1), DatagramParser()
    good = enc.pack(heartbeat())
    assert parser.feed(corrupt(good)) == []
    assert parser.rejected >= 1 and parser.last_error
    (msg,) = parser.feed(enc.pack(heartbeat()))  # no leftover from the bad datagram
    assert msg.get_type() == "HEARTBEAT"


@given(st.binary(max_size=600))
def test_random_bytes_never_raise(data: bytes) -> None:
    parser = DatagramParser()
    msgs = parser.feed(data)
    assert all(m.get_type() != "BAD_DATA" for m in msgs)


def test_many_random_datagrams_raise_the_rejected_counter() -> None:
    rng = random.Random(4)
    parser = DatagramParser()
    for _ in range(2000):
        parser.feed(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))))
    assert parser.rejected >= 1000  # nearly every random datagram holds some junk


def test_one_packet_datagrams_decode_as_the_byte_loop_does(monkeypatch) -> None:
    """A datagram that is one whole MAVLink 2 packet skips pymavlink's byte-by-byte framing; on
    the fuzzer's datagrams (bad CRC, unknown ids, cut short, random), well-formed ones and signed
    ones, it must answer as parse_buffer does: the same messages, field for field, the same
    rejections and counters (the fields by repr: NaN is one of the fuzzer's values)."""
    from swarmlink.adapters.mavlink import codec
    from swarmlink.adapters.mavlink.codec import Signing
    from swarmlink.testing.fuzz import bad_mavlink

    key = Signing(bytes(range(32)))
    signed = Encoder(5, 1, signing=key)
    good = [Encoder(9, 1).pack(heartbeat()), signed.pack(heartbeat()), signed.pack(heartbeat())]
    flipped = bytearray(good[0])
    flipped[2] = 2  # an incompat flag nobody defines: the byte loop's own refusal
    data = [*bad_mavlink(400, seed=11), *good, bytes(flipped), good[0] + good[0], good[1][:-3]]

    def answers(one_packet: bool) -> list:
        monkeypatch.setattr(codec, "_one_v2_packet", codec._one_v2_packet if one_packet
                            else lambda data: False)
        out = []
        for parser in (DatagramParser(), DatagramParser(key)):
            for d in data:
                msgs = parser.feed(d)
                out.append([(m.get_type(), m.get_srcSystem(), m.get_seq(), repr(m.to_dict()),
                             m.get_signed()) for m in msgs])
            out.append((parser.accepted, parser.rejected, parser.bad_signatures))
        return out

    fast = answers(True)
    assert sum(codec._one_v2_packet(d) for d in data) > 200  # most take the new path
    assert fast == answers(False)
    assert fast[-1][0] > 0 and fast[-1][1] > 0 and fast[-1][2] > 0  # all three kinds occurred
