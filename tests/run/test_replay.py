"""``swarmlink replay``: a recorded run's vehicles played to a station on 127.0.0.1, at pace."""

from __future__ import annotations

import dataclasses
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import DatagramParser
from swarmlink.run.fast import run_fast
from swarmlink.run.replay import replay


def _listener() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.5)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    return s


def _drain(s: socket.socket) -> list:
    parser, msgs = DatagramParser(), []
    while True:
        try:
            data, _ = s.recvfrom(65535)
        except TimeoutError:
            return msgs
        msgs.extend(parser.feed(data))


def test_replay_plays_the_vehicles_of_a_fast_run_at_the_pace_they_flew(tmp_path: Path) -> None:
    out = tmp_path / "run"
    scn = dataclasses.replace(scenario.default().with_overrides(units=2), time_limit_s=60.0)
    run_fast(scn, out, progress=False)
    log = mavutil.mavlink_connection(str(out / "flight.tlog"), dialect="common")
    recorded = 0
    while log.recv_match(type="GLOBAL_POSITION_INT") is not None:
        recorded += 1
    station = _listener()
    try:
        t0 = time.monotonic()
        done = replay(out, [station.getsockname()], speed=50.0)
        wall = time.monotonic() - t0
        msgs = _drain(station)
    finally:
        station.close()
    # every vehicle message, and nothing the agents sent (their setpoints stay in the log)
    kinds = {m.get_type() for m in msgs}
    assert "SET_POSITION_TARGET_GLOBAL_INT" not in kinds and "HEARTBEAT" in kinds
    assert {m.get_srcSystem() for m in msgs if m.get_type() == "HEARTBEAT"} == {1, 2}
    assert sum(m.get_type() == "GLOBAL_POSITION_INT" for m in msgs) == recorded
    assert done.vehicles == 2 and done.messages == len(msgs)
    # at ×50 the first 60 s of flight take 1.2 s: paced, not dumped at once
    assert done.span_s > 55 and wall >= 0.9 * done.span_s / 50.0


def test_replay_says_what_is_wrong(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "swarmlink", "replay", str(tmp_path), "--gcs",
                        "udp:127.0.0.1:14550"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no tlog to replay" in r.stderr
    r = subprocess.run([sys.executable, "-m", "swarmlink", "replay", str(tmp_path), "--gcs",
                        "tcp:127.0.0.1:5760"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "expected udp:HOST:PORT" in r.stderr
    with pytest.raises(ValueError, match="speed"):
        replay(tmp_path, [("127.0.0.1", 9)], speed=0.0)
