"""Lock-step across processes: an external clock drives a SITL with MAV_CMD_SIM_STEP, and the
SITL's COMMAND_ACK says its simulation has reached the requested time (a barrier)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from pymavlink import mavutil

from swarmlink.adapters.mavlink.codec import mavlink
from swarmlink.parts.vehicle.endpoint import MAV_CMD_SIM_STEP
from swarmlink.parts.vehicle.launch import SitlProcess

M = mavlink
WAIT_S = 20.0  # generous real-time bound on a loaded machine; never asserted as a speed


@pytest.fixture
def lockstepped() -> Iterator[tuple[SitlProcess, mavutil.mavfile]]:
    with SitlProcess(["--port", "0", "--lockstep"]) as p:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{p.port}", source_system=250,
                                          dialect="common")
        try:
            yield p, conn
        finally:
            conn.close()


def step_to(conn: mavutil.mavfile, t_s: float) -> list:
    """Send SIM_STEP(t_s) until its ACK comes back; return everything received meanwhile."""
    seen: list = []
    end = time.monotonic() + WAIT_S
    while time.monotonic() < end:
        conn.mav.command_long_send(1, 1, MAV_CMD_SIM_STEP, 0, t_s, 0, 0, 0, 0, 0, 0)
        stop = time.monotonic() + 0.5
        while time.monotonic() < stop:
            m = conn.recv_match(blocking=True, timeout=0.1)
            if m is None:
                continue
            seen.append(m)
            if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_SIM_STEP:
                assert m.result == M.MAV_RESULT_ACCEPTED
                return seen
    raise AssertionError(f"no ACK for SIM_STEP({t_s})")


def boot_ms(msgs: list) -> list[int]:
    return [m.time_boot_ms for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]


def test_external_clock_steps_the_sitl_and_the_ack_is_a_barrier(lockstepped) -> None:
    _, conn = lockstepped
    first = step_to(conn, 1.0)
    assert max(boot_ms(first)) == 1000  # 10 Hz stream: the last one stamped exactly at 1.0 s
    # with no step, time stands still: a TIMESYNC round trip shows nothing newer
    conn.mav.timesync_send(0, 123)
    reply = conn.recv_match(type="TIMESYNC", blocking=True, timeout=WAIT_S)
    assert reply is not None and reply.tc1 == 1_000_000_000  # ns of sim time
    second = step_to(conn, 3.0)
    stamps = boot_ms(second)
    assert max(stamps) == 3000 and min(stamps) > 1000
    # a repeated (retransmitted) step to a time already reached is ACKed and moves nothing
    again = step_to(conn, 2.0)
    assert all(t <= 3000 for t in boot_ms(again))


def test_in_process_clock_advance_drives_a_sitl_thread_on_a_real_socket() -> None:
    """The orchestrator's other option: one process, SITL loop in a thread, ``advance(dt)``."""
    import threading

    from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder
    from swarmlink.adapters.mavlink.transport import UdpTransport
    from swarmlink.parts.clock import StepClock
    from swarmlink.parts.vehicle.cli import build_parser, make_server

    clock = StepClock()
    server = make_server(build_parser().parse_args(["--port", "0"]), clock=clock)
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    try:
        with UdpTransport() as client:
            enc, parser = Encoder(250, 1), DatagramParser()
            client.send(enc.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
                        server.udp.local_address)
            stamps: list[int] = []
            end = time.monotonic() + WAIT_S
            while not server.node.endpoint.peers and time.monotonic() < end:
                time.sleep(0.01)  # step only once the SITL knows where to send (no lost stream)
            clock.advance(2.0)
            end = time.monotonic() + WAIT_S
            while (not stamps or max(stamps) < 2000) and time.monotonic() < end:
                item = client.recv(0.5)
                if item is not None:
                    stamps += boot_ms(parser.feed(item[0]))
            assert max(stamps) == 2000
    finally:
        server.stop.set()
        thread.join(timeout=WAIT_S)
        server.transport.close()
    assert not thread.is_alive()
