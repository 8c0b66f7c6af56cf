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


_RANGES = {"uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1), "uint16_t": (0, 2**16 - 1),
           "int16_t": (-(2**15), 2**15 - 1), "uint32_t": (0, 2**32 - 1),
           "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
           "int64_t": (-(2**63), 2**63 - 1)}


def _random_message(cls: type, rng: random.Random, zeros: bool = False):
    """An instance of ``cls`` with a random value of each field's type (all zeros: MAVLink 2
    then cuts the whole payload but one byte)."""
    values = []
    for t in cls.fieldtypes:
        if zeros:
            values.append(0)
        elif t in ("float", "double"):
            values.append(rng.choice([rng.uniform(-1e6, 1e6), 0.0, -0.0, float("inf")]))
        else:
            values.append(rng.randint(*_RANGES[t]))
    return cls(*values)


def _as_decoded(msg) -> dict:
    """Everything a decoded message holds, its header by value."""
    return {**vars(msg), "_header": vars(msg._header)}


def test_the_compiled_frames_pack_and_decode_what_pymavlink_does_for_every_plain_message() -> None:
    """Every dialect message of plain numbers, with random and with all-zero fields: the compiled
    frame packs pymavlink's bytes (sequence, ids, cut payload, CRC) and decodes them into the
    message pymavlink's decode makes, every attribute alike; the others stay pymavlink's."""
    from swarmlink.adapters.mavlink.codec import compiled

    rng = random.Random(13)
    plain = [cls for mid, cls in sorted(mavlink.mavlink_map.items()) if compiled(mid) is not None]
    assert len(plain) > 100 and mavlink.MAVLink_set_attitude_target_message not in plain  # q[4]
    assert mavlink.MAVLink_param_value_message not in plain  # char[16]
    ours = (mavlink.MAVLink_global_position_int_message, mavlink.MAVLink_heartbeat_message,
            mavlink.MAVLink_set_position_target_global_int_message,
            mavlink.MAVLink_position_target_global_int_message, mavlink.MAVLink_attitude_message)
    assert set(ours) <= set(plain)  # what a fast run sends every tick
    ref = mavlink.MAVLink(None, srcSystem=0, srcComponent=0)
    for cls in plain:
        for trial in range(4):
            sysid, compid, seq = rng.randint(1, 255), rng.randint(0, 255), rng.randint(0, 255)
            msg = _random_message(cls, rng, zeros=trial == 0)
            enc = Encoder(sysid, compid)
            enc.mav.seq = ref.seq = seq
            ref.srcSystem, ref.srcComponent = sysid, compid
            data = enc.pack(msg)
            assert data == bytes(msg.pack(ref)), (cls.msgname, trial)
            assert enc.mav.seq == (seq + 1) % 256
            assert _as_decoded(compiled(cls.id).decode(data)) == _as_decoded(
                mavlink.MAVLink(None).decode(bytearray(data))), (cls.msgname, trial)


def test_a_packet_whose_crc_fails_is_pymavlinks_to_refuse() -> None:
    from swarmlink.adapters.mavlink.codec import compiled

    data = bytearray(Encoder(9, 1).pack(heartbeat()))
    data[-1] ^= 0xFF
    assert compiled(0).decode(bytes(data)) is None
    parser = DatagramParser()
    assert parser.feed(bytes(data)) == [] and parser.rejected == 1
    assert "invalid MAVLink CRC" in parser.last_error
