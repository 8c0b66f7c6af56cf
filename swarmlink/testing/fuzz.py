"""Malformed input for fuzzing swarmlink's processes: MAVLink datagrams and CAN frames, seeded.

Every kind a networked process meets from a broken or hostile peer, in turn, so any count
covers them all: for MAVLink random bytes, truncated MAVLink 2 and MAVLink 1 packets, bad CRCs,
message ids outside the dialect, well-formed messages carrying NaN, infinities and extremes, and
well-formed commands for other targets; for CAN unknown ids, 11-bit ids, known ids with the
wrong DLC, out-of-range signal values, remote, error and CAN FD frames. ``bench/fuzz.py`` sends
10⁵ of each at live processes; the test suite a bounded 10⁴.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can

from swarmlink.adapters.can import FRAME_ID_MASK, database, decode, frame_id
from swarmlink.adapters.contracts import read_rejections
from swarmlink.adapters.mavlink.codec import Encoder, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP, POSITION_ONLY, VELOCITY_ONLY
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.errors import ProtocolError
from swarmlink.testing.bus import CanBus
from swarmlink.testing.mavlink import start_agent, start_sitl
from swarmlink.testing.processes import Processes

M = mavlink
MAVLINK_KINDS = ("random", "truncated_v2", "truncated_v1", "bad_crc", "unknown_id", "extreme",
                 "wrong_target")
CAN_KINDS = ("unknown_id", "standard_id", "wrong_dlc", "out_of_range", "remote", "error", "fd")
EXTREMES = (math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0)


def _valid(rng: random.Random, target: int) -> mavlink.MAVLink_message:
    """A well-formed message a vehicle, agent or hub acts on, with extreme field values."""
    x = rng.choice(EXTREMES)
    i32 = rng.choice((2**31 - 1, -(2**31), 0))
    pick = rng.randrange(6)
    if pick == 0:
        return M.MAVLink_set_position_target_global_int_message(
            0, target, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY, i32, i32, x,
            x, x, x, 0, 0, 0, x, x)
    if pick == 1:
        return M.MAVLink_set_position_target_local_ned_message(
            0, target, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, x, x, x, x, x, x, 0, 0, 0, x, x)
    if pick == 2:
        return M.MAVLink_global_position_int_message(
            rng.choice((0, 2**32 - 1)), i32, i32, i32, i32, 32767, -32768, 0, 65535)
    if pick == 3:
        cmd = rng.choice((MAV_CMD_SIM_STEP, M.MAV_CMD_DO_CHANGE_SPEED,
                          M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE))
        return M.MAVLink_command_long_message(target, 1, cmd, 0, x, x, x, x, x, x, x)
    if pick == 4:
        return M.MAVLink_param_set_message(target, 1, b"ORBIT_RADIUS_M", x, M.MAV_PARAM_TYPE_REAL32)
    return M.MAVLink_set_attitude_target_message(0, target, 1, 0, [x, x, x, x], x, x, x, x)


def bad_mavlink(count: int, seed: int = 0, target: int = 1) -> Iterator[bytes]:
    """``count`` datagrams, :data:`MAVLINK_KINDS` in turn, from random system ids."""
    rng = random.Random(seed)
    for k in range(count):
        kind = MAVLINK_KINDS[k % len(MAVLINK_KINDS)]
        enc = Encoder(rng.randrange(1, 256), rng.randrange(256))
        if kind == "random":
            yield rng.randbytes(rng.randrange(1, 300))
            continue
        wrong = rng.choice([t for t in (2, 77, 254) if t != target])
        msg = _valid(rng, wrong if kind == "wrong_target" else target)
        good = enc.pack(msg)
        if kind == "truncated_v2":
            yield good[: rng.randrange(1, len(good))]
        elif kind == "truncated_v1":
            v1 = bytes(msg.pack(enc.mav, force_mavlink1=True))
            yield v1[: rng.randrange(1, len(v1))]
        elif kind == "bad_crc":
            i = rng.randrange(10, len(good) - 2)
            yield good[:i] + bytes([good[i] ^ 0xA5]) + good[i + 1:]
        elif kind == "unknown_id":  # MAVLink 2 framing, a message id no dialect of ours has
            body = rng.randbytes(rng.randrange(0, 40))
            msgid = rng.randrange(60_000, 1 << 24)
            yield (bytes([0xFD, len(body), 0, 0, rng.randrange(256), enc.system_id, 1])
                   + msgid.to_bytes(3, "little") + body + rng.randbytes(2))
        else:  # extreme values, or a command for somebody else: well-formed all the same
            yield good


def bad_frames(count: int, seed: int = 0, names: tuple[str, ...] = ("RADIO_TX", "RADIO_CONFIG")
               ) -> Iterator[can.Message]:
    """``count`` frames no node can use, :data:`CAN_KINDS` in turn; each fails ``decode``.
    ``names``: the DBC messages whose ids the wrong-DLC frames use (those a target listens to)."""
    rng = random.Random(seed)
    known = {m.frame_id for m in database().messages}
    made = 0
    while made < count:
        kind = CAN_KINDS[made % len(CAN_KINDS)]
        fid = frame_id(rng.choice(names), rng.randrange(1, 128))
        if kind == "unknown_id":  # an unused message type of ours, or any id that is no frame
            raw = rng.randrange(1 << 29)
            if (raw & FRAME_ID_MASK) in known:
                continue
            m = can.Message(arbitration_id=raw, is_extended_id=True, data=rng.randbytes(8))
        elif kind == "standard_id":
            m = can.Message(arbitration_id=rng.randrange(0x800), is_extended_id=False,
                            data=rng.randbytes(rng.randrange(9)))
        elif kind == "wrong_dlc":
            m = can.Message(arbitration_id=fid, is_extended_id=True,
                            data=rng.randbytes(rng.randrange(8)))
        elif kind == "out_of_range":  # RADIO_TX tx_dbm 327.67 dBm, or a law code 7..15
            tx, config = frame_id("RADIO_TX", 9), frame_id("RADIO_CONFIG", 126)
            if rng.random() < 0.5:
                m = can.Message(arbitration_id=tx, is_extended_id=True,
                                data=bytes([rng.randrange(256), 0xDF, 0x0C, 0xFF, 0x7F, 0, 0, 0]))
            else:
                law = rng.randrange(7, 16)
                data = bytearray(8)
                data[0], data[1] = (law & 1) << 7, law >> 1  # law: bits 7..10 of RADIO_CONFIG
                m = can.Message(arbitration_id=config, is_extended_id=True, data=bytes(data))
        elif kind == "remote":
            m = can.Message(arbitration_id=fid, is_extended_id=True, is_remote_frame=True, dlc=8)
        elif kind == "error":
            m = can.Message(arbitration_id=fid, is_extended_id=True, is_error_frame=True,
                            data=rng.randbytes(8))
        else:
            m = can.Message(arbitration_id=fid, is_extended_id=True, is_fd=True,
                            data=rng.randbytes(64))
        try:
            decode(m)
        except ProtocolError:
            made += 1
            yield m
        else:  # pragma: no cover - the generator is wrong if this happens
            raise AssertionError(f"frame {m} decodes; it is not bad")


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` (Linux /proc), MB; NaN where it cannot be read."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


@dataclass
class FuzzResult:
    """One target process after the flood: alive, what it counted, how its memory moved."""

    target: str
    sent: int
    alive: bool
    rss_growth_mb: float
    rejected: dict[str, int] | None  # its counters file, written at its SIGTERM
    traceback: bool  # its log holds a Python traceback
    log_lines: int  # what the flood cost its log (each kind at most once a second)


def fuzz_swarm(procs: Processes, work_dir: Path, count: int, seed: int = 0) -> list[FuzzResult]:
    """A bus server, a hub, a radio host, a SITL and its agent, each sent ``count`` malformed
    datagrams or frames (the agent on both its sockets); then stopped, their counters read."""
    bus = CanBus(procs)
    common = ["--scenario", "default", "--units", 2, "--bus", bus.spec]
    hub = procs.module("hub", "swarmlink.parts.hub", *common, "--port", 0,
                       "--counters", work_dir / "hub.json")
    radio = procs.module("radiohost", "swarmlink.parts.radio.host", *common,
                         "--counters", work_dir / "radio.json")
    sitl = start_sitl(procs, speedup=1.0, station=False,
                      args=["--counters", work_dir / "sitl.json"])
    agent = start_agent(procs, sitl.address, hub=hub.ready.address("udp"), bus=bus.spec,
                        args=["--units", 2, "--counters", work_dir / "agent.json"])
    time.sleep(1.0)  # up and flying before the baseline
    rss0 = {c.name: rss_mb(c.proc.pid) for c in (hub, radio, sitl.child, agent)}
    with UdpTransport() as tx:
        for address in (sitl.address, hub.ready.address("udp"), agent.ready.address("swarm_udp"),
                        agent.ready.address("vehicle_udp")):
            for k, data in enumerate(bad_mavlink(count, seed, target=1)):
                tx.send(data, address)
                if k % 200 == 199:  # small batches: the kernel's socket buffers, not a DoS
                    time.sleep(0.002)
    client = bus.open(receive=())
    for m in bad_frames(count, seed, names=("RADIO_POSITION", "RADIO_CONFIG")):
        client.send(m)
    time.sleep(2.0)  # let each drain what is queued
    results = []
    for name, child, counters in (("sitl", sitl.child, "sitl.json"), ("agent", agent, "agent.json"),
                                  ("hub", hub, "hub.json"), ("radiohost", radio, "radio.json")):
        alive = child.alive
        growth = rss_mb(child.proc.pid) - rss0[child.name]
        child.stop()
        rejected = read_rejections(work_dir / counters)
        log_text = child.log_path.read_text() if child.log_path is not None else ""
        sent = 2 * count if name == "agent" else count
        results.append(FuzzResult(name, sent, alive, growth, rejected, "Traceback" in log_text,
                                  len(log_text.splitlines())))
    bus.close()
    return results
