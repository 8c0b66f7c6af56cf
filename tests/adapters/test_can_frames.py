"""The DBC frames: golden bytes for every message, round trips, and precise decode errors."""

from __future__ import annotations

import can
import cantools
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmlink.adapters.can import (
    FRAME_ID_MASK,
    MEDIUM_NODE_ID,
    choices,
    database,
    dbc_path,
    decode,
    encode,
    frame_id,
)
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws.power import LAWS

# (frame, source node, signals, 29-bit ID, payload hex). RADIO_TX was derived by hand:
# seq=1 -> byte0 01; pa_level 31 in bits 8-12 and law 6 (direct) in bits 13-16 -> byte1 0xDF;
# dest 6 in bits 17-23 -> byte2 0x0C; tx_dbm -5.00 = raw -500 = 0xFE0C little-endian -> 0C FE;
# psdu_bytes 66 in bits 40-46 -> byte5 0x42.
GOLDEN = [
    ("RADIO_TX", 5, dict(seq=1, pa_level=31, law="direct", dest=6, tx_dbm=-5.0, psdu_bytes=66),
     0x08010005, "01df0c0cfe420000"),
    ("RADIO_ACK", 6, dict(dest=3, seq=200, rssi_dbm=-70.0, tx_dbm=0.0, lqi=107),
     0x08010106, "03c8a8e400006b00"),
    ("RADIO_RSSI", MEDIUM_NODE_ID,
     dict(receiver=6, transmitter=3, seq=200, kind="ack", delivered="delivered", lqi=90,
          rssi_dbm=-71.25, cir_db=-6.02),
     0x0801027F, "8601f25a2be4a6fd"),
    ("RADIO_STATUS", 5, dict(energy_mJ=1234.56, tx_count=300, rx_count=65535),
     0x14010305, "40e201002c01ffff"),
    ("RADIO_ERRORS", 5, dict(drop_count=7, bad_frame_count=10000, uptime_s=42),
     0x14010405, "0700001027002a00"),
    ("RADIO_CONFIG", 126,
     dict(target=0, law="centralised_sigmoid", role="client", server=6, pa_level=31,
          r_t_dbm=-70.0, period_ms=50),
     0x0401057E, "80c1f051c9650000"),
    # z_m is unsigned with offset -1000 m and 0.2 m steps (to 12 107 m): -12.4 -> raw 4938 = 0x134A
    ("RADIO_POSITION", 5, dict(x_m=-1.5, y_m=1234.56, z_m=-12.4),
     0x0C010605, "6affff40e2014a13"),
    # seq 7; peer 3 in bits 8-14; peer_seq 200 in bits 15-22; lqi 107 in bits 23-30;
    # rssi_dbm -71.00 = raw -7100 = 0xE444 in bits 32-47
    ("RADIO_LINK", 5, dict(seq=7, peer=3, peer_seq=200, lqi=107, rssi_dbm=-71.0),
     0x08010705, "0703e43544e40000"),
]


def test_golden_covers_every_dbc_frame() -> None:
    assert {g[0] for g in GOLDEN} == {m.name for m in database().messages}


@pytest.mark.parametrize(("name", "node", "signals", "can_id", "payload"), GOLDEN,
                         ids=[g[0] for g in GOLDEN])
def test_golden_bytes_round_trip(name, node, signals, can_id, payload) -> None:
    msg = encode(name, node, **signals)
    assert msg.is_extended_id
    assert msg.arbitration_id == can_id
    assert msg.data.hex() == payload
    back = decode(can.Message(arbitration_id=can_id, is_extended_id=True,
                              data=bytes.fromhex(payload)))
    assert back.name == name and back.node_id == node
    for k, v in signals.items():
        assert back[k] == pytest.approx(v, abs=1e-9) if isinstance(v, float) else back[k] == v


def test_law_names_are_the_registry() -> None:
    # one source of names: the DBC's VAL_ table and swarmlink.power.LAWS agree
    assert set(choices("RADIO_TX", "law")) == set(LAWS)
    assert choices("RADIO_CONFIG", "law") == choices("RADIO_TX", "law")


def test_node_id_rides_in_the_low_bits() -> None:
    for nid in (1, 50, 125, 127):
        assert frame_id("RADIO_TX", nid) & ~FRAME_ID_MASK == nid
    with pytest.raises(ParameterError, match="node_id"):
        frame_id("RADIO_TX", 0)
    with pytest.raises(ParameterError, match="RADIO_NOPE"):
        encode("RADIO_NOPE", 1)


def test_encode_rejects_out_of_range() -> None:
    with pytest.raises(ParameterError, match="RADIO_TX"):
        encode("RADIO_TX", 1, seq=1, pa_level=31, law="direct", dest=6, tx_dbm=40.0, psdu_bytes=34)
    with pytest.raises(ParameterError, match="RADIO_TX"):
        encode("RADIO_TX", 1, seq=1, pa_level=31, law="warp", dest=6, tx_dbm=0.0, psdu_bytes=34)


TX_ID = 0x08010005
BAD = [
    # (what it is, message) -> ProtocolError naming it
    ("unknown type", can.Message(arbitration_id=0x0803FF05, is_extended_id=True, data=bytes(8)),
     "unknown message type"),
    ("11-bit id", can.Message(arbitration_id=0x123, is_extended_id=False, data=bytes(8)),
     "11-bit"),
    ("short DLC", can.Message(arbitration_id=TX_ID, is_extended_id=True, data=bytes(5)), "DLC 5"),
    ("empty", can.Message(arbitration_id=TX_ID, is_extended_id=True, data=b""), "DLC 0"),
    ("tx_dbm 327.67", can.Message(arbitration_id=TX_ID, is_extended_id=True,
                                  data=bytes.fromhex("01df0cff7f220000")), "tx_dbm=327.67"),
    ("law 15", can.Message(arbitration_id=TX_ID, is_extended_id=True,
                           data=bytes.fromhex("01ff0d0cfe220000")), "law=15"),
    ("node 0", can.Message(arbitration_id=0x08010000, is_extended_id=True, data=bytes(8)),
     "node ID 0"),
    ("remote frame", can.Message(arbitration_id=TX_ID, is_extended_id=True, is_remote_frame=True),
     "remote"),
]


@pytest.mark.parametrize(("what", "msg", "match"), BAD, ids=[b[0] for b in BAD])
def test_decode_names_what_is_wrong(what, msg, match) -> None:
    with pytest.raises(ProtocolError, match=match) as err:
        decode(msg)
    assert f"0x{msg.arbitration_id:08X}" in str(err.value)


@given(st.binary(min_size=8, max_size=8), st.sampled_from([m.name for m in database().messages]))
def test_any_payload_decodes_or_raises_protocol_error(data: bytes, name: str) -> None:
    msg = can.Message(arbitration_id=frame_id(name, 9), is_extended_id=True, data=data)
    try:
        f = decode(msg)
    except ProtocolError:
        return
    assert f.name == name and f.node_id == 9


def test_shipped_dbc_is_a_file_cantools_loads() -> None:
    db = cantools.database.load_file(dbc_path(), strict=True)
    assert len(db.messages) == len(database().messages)
    assert all(m.is_extended_frame and m.length == 8 for m in db.messages)


def test_clamp_and_wrap_follow_the_dbc_ranges() -> None:
    from swarmlink.adapters.can import clamp, signal_range, wrap

    assert signal_range("RADIO_RSSI", "cir_db") == (-300.0, 300.0)
    assert clamp("RADIO_RSSI", "cir_db", 1e9) == 300.0 and clamp("RADIO_RSSI", "cir_db", -5.0) == -5.0
    assert wrap("RADIO_STATUS", "tx_count", 65536 + 7) == 7
    assert wrap("RADIO_ERRORS", "drop_count", 2**24) == 0
    # what they return always encodes
    encode("RADIO_POSITION", 3, x_m=clamp("RADIO_POSITION", "x_m", 1e7),
           y_m=clamp("RADIO_POSITION", "y_m", -1e7), z_m=clamp("RADIO_POSITION", "z_m", 5000.0))


@pytest.mark.parametrize("alt_m", [4500.0, 10_000.0, 12_107.0, -1000.0])
def test_radio_position_carries_the_thesis_release_altitudes(alt_m: float) -> None:
    """§4.5.1 releases from 4500 m; the frame carries at least 10 km, in 0.2 m steps."""
    f = decode(encode("RADIO_POSITION", 3, x_m=0.0, y_m=0.0, z_m=alt_m))
    assert f["z_m"] == pytest.approx(alt_m, abs=0.1)


def test_dbc_version_names_the_frame_layout() -> None:
    """Version 2: RADIO_TX carries psdu_bytes, RADIO_LINK exists, RADIO_POSITION's z reaches 12 km."""
    assert database().version == "swarmlink radio 2"


def _signal_values(name: str) -> st.SearchStrategy[dict]:
    """Any valid physical values of frame ``name``: choice names, or numbers on the DBC's steps."""
    fields = {}
    for sig in database().get_message_by_name(name).signals:
        if sig.choices:
            fields[sig.name] = st.sampled_from([str(v) for v in sig.choices.values()])
        else:
            lo = round((sig.minimum - sig.offset) / sig.scale)
            hi = round((sig.maximum - sig.offset) / sig.scale)
            fields[sig.name] = st.integers(lo, hi).map(
                lambda raw, s=sig: raw * s.scale + s.offset)
    return st.fixed_dictionaries(fields)


@given(st.sampled_from([m.name for m in database().messages]).flatmap(
    lambda name: st.tuples(st.just(name), _signal_values(name))))
def test_compiled_codec_packs_the_bytes_cantools_packs(case) -> None:
    name, values = case
    ours = encode(name, 9, **values).data
    assert bytes(ours) == database().get_message_by_name(name).encode(values, strict=True)


@given(st.binary(min_size=8, max_size=8), st.sampled_from([m.name for m in database().messages]))
def test_compiled_codec_unpacks_what_cantools_unpacks(data: bytes, name: str) -> None:
    theirs = database().get_message_by_name(name).decode(data, decode_choices=True)
    try:
        f = decode(can.Message(arbitration_id=frame_id(name, 9), is_extended_id=True, data=data))
    except ProtocolError:  # out of range or no known choice: cantools decodes what we refuse
        return
    assert dict(f.signals) == {k: str(v) if not isinstance(v, int | float) else v
                               for k, v in theirs.items()}


def test_encode_names_missing_and_unknown_signals() -> None:
    with pytest.raises(ParameterError, match=r"RADIO_LINK from node 1: .*missing \['seq'\]"):
        encode("RADIO_LINK", 1, peer=3, peer_seq=200, lqi=107, rssi_dbm=-71.0)
    with pytest.raises(ParameterError, match=r"unknown \['volume'\]"):
        encode("RADIO_LINK", 1, seq=7, peer=3, peer_seq=200, lqi=107, rssi_dbm=-71.0, volume=11)
