"""Bus factory (virtual, in one process) and recording with python-can's writers."""

from __future__ import annotations

import subprocess
import sys
import time
from collections import deque
from pathlib import Path

import can
import pytest

from swarmlink.adapters.can import FRAME_ID_MASK, dbc_path, decode, encode
from swarmlink.adapters.can.bus import open_bus, parse_spec, remote_spec
from swarmlink.adapters.can.record import open_writer, record
from swarmlink.errors import ParameterError
from swarmlink.parts.radio import table53
from swarmlink.parts.radio.loop import Router, run_lockstep


def test_parse_spec() -> None:
    assert parse_spec("virtual:x") == ("virtual", "x")
    assert parse_spec(remote_spec(5555)) == ("remote", "ws://127.0.0.1:5555/")
    assert parse_spec("socketcan:vcan0") == ("socketcan", "vcan0")
    for bad in ("virtual", "udp:1", "remote:", ""):
        with pytest.raises(ParameterError, match="bus"):
            parse_spec(bad)


def test_virtual_bus_carries_dbc_frames_to_the_others_only() -> None:
    a, b = open_bus("virtual:test_factory"), open_bus("virtual:test_factory")
    try:
        a.send(encode("RADIO_TX", 3, seq=9, pa_level=11, law="direct", dest=6, tx_dbm=-10.0, psdu_bytes=34))
        got = b.recv(timeout=2.0)
        assert got is not None and decode(got)["tx_dbm"] == -10.0
        assert a.recv(timeout=0.05) is None  # no echo of one's own frames, as on a wire
    finally:
        a.shutdown()
        b.shutdown()


def test_record_from_a_bus(tmp_path: Path) -> None:
    a, b = open_bus("virtual:test_record"), open_bus("virtual:test_record")
    try:
        for k in range(30):
            a.send(encode("RADIO_TX", 2, seq=k, pa_level=31, law="fixed", dest=0, tx_dbm=0.0, psdu_bytes=34))
        n = record(b, tmp_path / "r.asc", duration_s=30.0, max_frames=30)
    finally:
        a.shutdown()
        b.shutdown()
    assert n == 30
    seqs = [decode(m)["seq"] for m in can.LogReader(tmp_path / "r.asc")]
    assert seqs == list(range(30))
    with pytest.raises(ParameterError, match="suffix"):
        open_writer(tmp_path / "r.csv")


@pytest.mark.parametrize("suffix", [".blf", ".asc"])
def test_cantools_decode_reads_a_recording(tmp_path: Path, suffix: str) -> None:
    rec = tmp_path / f"run{suffix}"
    writer = open_writer(rec)
    sent: list[can.Message] = []

    def tap(m: can.Message) -> None:
        sent.append(m)
        writer.on_message_received(m)

    run_lockstep(Router([*table53.nodes(), table53.air()], tap=tap), 1.0, table53.PERIOD_S)
    writer.stop()
    back = list(can.LogReader(rec))
    assert [(m.arbitration_id, bytes(m.data)) for m in back] == [
        (m.arbitration_id, bytes(m.data)) for m in sent
    ]
    # `cantools decode` reads candump text: python-can's own converter makes it from .blf/.asc
    log = tmp_path / "run.log"
    subprocess.run([sys.executable, "-m", "can.logconvert", str(rec), str(log)], check=True,
                   timeout=60, capture_output=True)
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "-s", "-m", hex(FRAME_ID_MASK), dbc_path()],
        stdin=log.open(), capture_output=True, text=True, timeout=60, check=True,
    ).stdout.splitlines()
    assert len(out) == len(sent)
    decoded = [line for line in out if " :: RADIO_" in line]
    assert len(decoded) == len(sent)  # every frame found in the DBC, none "Unknown frame id"
    assert any("RADIO_ACK(" in line and "rssi_dbm:" in line for line in decoded)
    assert any("RADIO_RSSI(" in line and "kind: ack" in line for line in decoded)


def test_memory_network_is_a_wire_with_filters_applied_on_delivery():
    from swarmlink.adapters.can.bus import MemoryCanNetwork

    wire = MemoryCanNetwork()
    radios = wire.bus(receive=("RADIO_POSITION",))
    hub = wire.bus(receive=("RADIO_RSSI",))
    everyone = wire.bus()
    pos = encode("RADIO_POSITION", 3, x_m=1.0, y_m=2.0, z_m=3.0)
    radios.send(encode("RADIO_POSITION", 4, x_m=0.0, y_m=0.0, z_m=0.0))  # never to itself
    everyone.send(pos)
    assert radios.recv(0.0) is pos and radios.recv(0.0) is None  # the same frame, not a copy
    assert hub.recv(0.0) is None  # filtered out on delivery
    assert decode(everyone.recv(0.0)).node_id == 4
    # routes are kept per frame id: new filters, a new bus and a bus gone all re-route
    hub.set_filters([{"can_id": pos.arbitration_id, "can_mask": 0x1FFFFFFF, "extended": True}])
    late = wire.bus(receive=("RADIO_POSITION",))
    everyone.send(pos)
    assert hub.recv(0.0) is pos and late.recv(0.0) is pos and radios.recv(0.0) is pos
    late.shutdown()
    everyone.send(pos)
    assert hub.recv(0.0) is pos and late._queue == deque()
    for b in (radios, hub, everyone):
        b.shutdown()
    with pytest.raises(can.CanOperationError):
        radios.send(pos)


def test_the_bus_server_runs_no_periodic_task_a_client_asks_for(swarmlink_can_bus):
    """One request with a 1 µs period once made the server push 178 286 frames in 6 s."""
    sender, watch = swarmlink_can_bus.open(), swarmlink_can_bus.open()
    task = sender.send_periodic(encode("RADIO_POSITION", 9, x_m=1.0, y_m=2.0, z_m=3.0), 1e-6,
                                duration=1.0)
    deadline = time.monotonic() + 2.0
    flood = 0
    while time.monotonic() < deadline:
        if watch.recv(timeout=0.1) is not None:
            flood += 1
    task.stop()
    assert flood == 0
    # the server still carries what a client sends itself
    sender.send(encode("RADIO_POSITION", 9, x_m=4.0, y_m=5.0, z_m=6.0))
    got = watch.recv(timeout=10.0)
    assert got is not None and decode(got)["x_m"] == 4.0
