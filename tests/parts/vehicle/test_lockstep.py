"""Lock-step across processes: an external clock drives a SITL with MAV_CMD_SIM_STEP, and the
SITL's COMMAND_ACK says its simulation has reached the requested time (a barrier)."""

from __future__ import annotations

import json
import struct
import threading
import time

import pytest

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.parts.clock import StepClock
from swarmlink.parts.daemon import serve
from swarmlink.parts.vehicle.cli import build_parser, make_loop
from swarmlink.parts.vehicle.node import snap_to_tick
from swarmlink.testing.mavlink import WAIT_S

M = mavlink


@pytest.fixture
def lockstepped(swarmlink_sitl):
    sitl = swarmlink_sitl(lockstep=True)
    return sitl, sitl.station


def boot_ms(msgs: list) -> list[int]:
    return [m.time_boot_ms for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]


def test_external_clock_steps_the_sitl_and_the_ack_is_a_barrier(lockstepped) -> None:
    _, conn = lockstepped
    first = conn.step_to(1.0)
    assert max(boot_ms(first)) == 1000  # 10 Hz stream: the last one stamped exactly at 1.0 s
    # with no step, time stands still: a TIMESYNC round trip shows nothing newer
    conn.conn.mav.timesync_send(0, 123)
    reply = conn.conn.recv_match(type="TIMESYNC", blocking=True, timeout=WAIT_S)
    assert reply is not None and reply.tc1 == 1_000_000_000  # ns of sim time
    second = conn.step_to(3.0)
    stamps = boot_ms(second)
    assert max(stamps) == 3000 and min(stamps) > 1000
    # a repeated (retransmitted) step to a time already reached is ACKed and moves nothing
    again = conn.step_to(2.0)
    assert all(t <= 3000 for t in boot_ms(again))


def test_in_process_clock_advance_drives_a_sitl_thread_on_a_real_socket() -> None:
    """The other way to lock-step: the vehicle's loop served in a thread, ``advance(dt)``."""
    clock = StepClock()
    loop = make_loop(build_parser().parse_args(["--port", "0"]), clock=clock)
    stop = threading.Event()
    thread = threading.Thread(target=serve, args=(loop, stop.is_set), daemon=True)
    thread.start()
    try:
        with UdpTransport() as client:
            enc, parser = Encoder(250, 1), DatagramParser()
            client.send(enc.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
                        loop.transport.local_address)
            stamps: list[int] = []
            end = time.monotonic() + WAIT_S
            while not loop.node.endpoint.peers and time.monotonic() < end:
                time.sleep(0.01)  # step only once the SITL knows where to send (no lost stream)
            clock.advance(2.0)
            end = time.monotonic() + WAIT_S
            while (not stamps or max(stamps) < 2000) and time.monotonic() < end:
                item = client.recv(0.5)
                if item is not None:
                    stamps += boot_ms(parser.feed(item[0]))
            assert max(stamps) == 2000
    finally:
        stop.set()
        thread.join(timeout=WAIT_S)
        loop.close()
    assert not thread.is_alive()


def test_a_step_target_sent_as_float32_reaches_its_tick():
    """SIM_STEP's param1 is a float32: 0.7 arrives as 0.69999999, which is still the 70th tick."""
    f32 = struct.unpack("f", struct.pack("f", 0.7))[0]
    assert f32 < 0.7 and snap_to_tick(f32, 0.01) == pytest.approx(0.7, abs=1e-15)
    assert snap_to_tick(1000.0 + 2e-5, 0.01) == pytest.approx(1000.0, abs=1e-9)  # float32 at 1000 s
    assert snap_to_tick(0.695, 0.01) == 0.695  # a real mid-tick target stays where it is


def _sim_step_reply(sender: UdpTransport, address, t_s: float, sysid: int = 66) -> int:
    """A SIM_STEP from ``sender`` (any system id: ids prove nothing); the result of the ACK
    addressed to it (the SITL sends every ACK to every peer, as one MAVLink channel does)."""
    enc, parser = Encoder(sysid, 1), DatagramParser()
    end = time.monotonic() + WAIT_S
    while time.monotonic() < end:
        sender.send(enc.pack(M.MAVLink_command_long_message(0, 0, MAV_CMD_SIM_STEP, 0, t_s,
                                                            0, 0, 0, 0, 0, 0)), address)
        sender.wait(0.5)
        for data, _ in sender.drain(100):
            for m in parser.feed(data):
                if (m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_SIM_STEP
                        and m.target_system == sysid):
                    return int(m.result)
    raise AssertionError("no ACK")


def test_only_the_clocks_owner_steps_it_and_never_past_the_horizon(swarmlink_sitl, tmp_path):
    counters = tmp_path / "sitl.json"
    sitl = swarmlink_sitl(lockstep=True, args=["--horizon-s", 30, "--counters", counters])
    owner = sitl.station
    owner.step_to(1.0)  # the first step taken makes its sender the owner
    with UdpTransport() as forger:
        # another party with a target of 0 (and any system id: ids prove nothing): refused
        assert _sim_step_reply(forger, sitl.address, 3000.0) == M.MAV_RESULT_DENIED
    msgs = owner.step_to(2.0)
    assert max(boot_ms(msgs)) == 2000  # the owner's clock, moved only by the owner
    with pytest.raises(AssertionError, match="refused"):
        owner.step_to(31.0)  # past the horizon: even the owner
    sitl.close()
    rejected = json.loads(counters.read_text())["rejected"]
    assert rejected["sim_step_foreign"] >= 1 and rejected["sim_step_past_horizon"] >= 1
    log = sitl.child.log_path.read_text()
    assert "refused: the clock is" in log and "past the horizon 30 s" in log


def test_clock_from_names_the_owner_before_anyone_steps(swarmlink_sitl):
    with UdpTransport() as clock, UdpTransport() as early:
        host, port = clock.local_address
        sitl = swarmlink_sitl(lockstep=True, station=False, args=["--clock-from", f"{host}:{port}"])
        # the first to step is not the one named: refused (no trust on first use here)
        assert _sim_step_reply(early, sitl.address, 1.0, sysid=66) == M.MAV_RESULT_DENIED
        assert _sim_step_reply(clock, sitl.address, 1.0, sysid=67) == M.MAV_RESULT_ACCEPTED
