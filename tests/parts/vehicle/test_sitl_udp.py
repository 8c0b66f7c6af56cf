"""Real SITL processes on real UDP sockets (127.0.0.1, OS-chosen ports) and a pymavlink client.

Intervals are measured on the vehicle's own clock (``time_boot_ms``), never the wall clock.
"""

from __future__ import annotations

import itertools
import math
import random
import statistics
import time
from collections.abc import Iterator

import pytest

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP, VELOCITY_ONLY
from swarmlink.adapters.mavlink.transport import UdpTransport
from swarmlink.parts.vehicle.cli import BASE_PORT, instance_port
from swarmlink.run.children import ChildError
from swarmlink.testing.mavlink import WAIT_S, Sitl, Station, start_sitl
from swarmlink.testing.processes import Processes

M = mavlink


@pytest.fixture(scope="module")
def listener() -> Iterator[UdpTransport]:
    t = UdpTransport()
    yield t
    t.close()


@pytest.fixture(scope="module")
def sitl(listener: UdpTransport, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sitl]:
    """One SITL for the module's read-only checks (a JSBSim start costs seconds)."""
    procs = Processes(tmp_path_factory.mktemp("sitl"))
    vehicle = start_sitl(procs, speedup=4, out=[f"udp:127.0.0.1:{listener.local_address[1]}"])
    yield vehicle
    vehicle.close()
    procs.close()


@pytest.fixture(scope="module")
def gcs(sitl: Sitl) -> Station:
    assert sitl.station is not None
    return sitl.station


def test_client_sees_a_fixed_wing_heartbeat_in_mavlink2(sitl: Sitl, gcs: Station) -> None:
    hb = gcs.wait_message("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.type == M.MAV_TYPE_FIXED_WING
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing
    assert sitl.child.ready["sysid"] == "1" and sitl.system_id == 1


def test_position_arrives_at_the_requested_interval(gcs) -> None:
    gp_id = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gp_id, 250_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    first = gcs.wait_message("GLOBAL_POSITION_INT").time_boot_ms
    stamps: list[int] = []
    while len(stamps) < 12:
        m = gcs.wait_message("GLOBAL_POSITION_INT")
        if m.time_boot_ms > first + 300:  # messages queued before the change have gone by
            stamps.append(m.time_boot_ms)
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert all(abs(g - 250) <= 25 for g in gaps), gaps  # ±10%
    assert statistics.median(gaps) == pytest.approx(250, rel=0.1)
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gp_id, 0)  # back to the default


def test_position_is_plausible_in_mavlink_units(gcs) -> None:
    gp = gcs.wait_message("GLOBAL_POSITION_INT")
    assert gp.lat == pytest.approx(473977420, abs=100_000)  # degE7, within ~1 km of the release
    assert gp.lon == pytest.approx(85455940, abs=150_000)
    assert 0 < gp.relative_alt <= 300_000  # mm above home, descending from 300 m
    assert math.hypot(gp.vx, gp.vy) == pytest.approx(700, rel=0.3)  # cm/s


def test_every_command_is_acked(gcs) -> None:
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_UNSUPPORTED
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait_message("HOME_POSITION").altitude == 488_000  # mm: the default terrain
    # a wall-clock SITL refuses lock-step commands rather than ignoring them
    assert gcs.command(MAV_CMD_SIM_STEP, 100.0).result == M.MAV_RESULT_DENIED


def test_parameters_are_served(gcs) -> None:
    gcs.conn.mav.param_request_list_send(1, 1)
    names = set()
    end = time.monotonic() + WAIT_S
    while len(names) < 3 and time.monotonic() < end:
        pv = gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if pv is not None:
            names.add(pv.param_id)
    assert names == {"SP_TIMEOUT_S", "ORBIT_RADIUS_M", "BANK_MAX_DEG"}


def test_out_listener_gets_the_stream_without_asking(listener: UdpTransport, gcs) -> None:
    parser = DatagramParser()  # the listener never sends; it only decodes
    kinds: set[str] = set()
    end = time.monotonic() + WAIT_S
    while not {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= kinds and time.monotonic() < end:
        item = listener.recv(0.5)
        if item is not None:
            kinds |= {m.get_type() for m in parser.feed(item[0])}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= kinds


def test_instance_numbering_follows_ardupilot() -> None:
    assert instance_port(0) == BASE_PORT and instance_port(3) == BASE_PORT + 30


def test_instance_gives_the_system_id_and_bad_arguments_fail_loudly(swarmlink_sitl) -> None:
    assert swarmlink_sitl(instance=3, lockstep=True, station=False).system_id == 4
    with pytest.raises(ChildError, match="no JSBSim aircraft 'no-such-glider'"):  # its stderr
        swarmlink_sitl(args=["--aircraft", "no-such-glider"], station=False)


def test_flood_of_bad_datagrams_is_counted_and_survived(swarmlink_sitl) -> None:
    """10⁴ random, truncated and bad-CRC datagrams, then NaN setpoints: no crash, counters rise."""
    rng = random.Random(44)
    enc = Encoder(255, 190)
    good = enc.pack(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, 5.0, 0, 0, 0, 0, 0, 0, 0))
    sitl = swarmlink_sitl(speedup=4, args=["--log-level", "INFO"])
    p, address, conn = sitl.child, sitl.address, sitl.station
    with UdpTransport() as tx:
        if True:
            conn.wait_message("HEARTBEAT")
            sent = 0
            for batch in range(100):  # batches small enough for the kernel's socket buffer
                for i in range(100):
                    kind = (batch * 100 + i) % 3
                    if kind == 0:  # random bytes
                        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120)))
                    elif kind == 1:  # a real packet cut short
                        data = good[: rng.randrange(1, len(good) - 1)]
                    else:  # a real packet with one payload byte changed: CRC fails
                        k = rng.randrange(10, len(good) - 2)
                        data = good[:k] + bytes([good[k] ^ 0x55]) + good[k + 1:]
                    tx.send(data, address)
                    sent += 1
                # barrier: the SITL handles datagrams in order, so this answer means the batch
                # was read (or dropped by the kernel, which the counter check below tolerates)
                conn.command(M.MAV_CMD_NAV_TAKEOFF)
            assert sent == 10_000
            status = conn.wait_message("SYS_STATUS", lambda m: m.errors_comm >= 9_000)
            assert status.errors_comm <= 65535
            # NaN and out-of-range setpoints: rejected and logged, the process carries on
            conn.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0,
                float("nan"), 1.0, 0, 0, 0, 0, 0, 0)
            conn.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0,
                900.0, 0.0, 0, 0, 0, 0, 0, 0)
            assert conn.command(M.MAV_CMD_REQUEST_MESSAGE,
                           M.MAVLINK_MSG_ID_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
            assert conn.wait_message("HEARTBEAT").type == M.MAV_TYPE_FIXED_WING
            assert p.alive
    sitl.close()
    assert p.log_path is not None
    text = p.log_path.read_text()
    assert "rejected input from" in text
    assert "rejected SET_POSITION_TARGET_LOCAL_NED" in text and "non-finite" in text
    assert "above 100.0 m/s" in text
    assert "Traceback" not in text


@pytest.mark.parametrize(
    "argv, reason",
    [
        (["--speedup", "0"], "speedup"),
        (["--out", "tcp:127.0.0.1:14550"], "udp:HOST:PORT"),
        (["--alt-m", "100", "--terrain-alt-m", "400"], "above the terrain"),
        (["--instance", "300"], "--instance"),
        (["--fdm-rate-hz", "0"], "fdm_rate_hz"),
        (["--param", "ORBIT_RADIUS_M=0.5"], "vehicle 1: ORBIT_RADIUS_M=0.5 outside [1, 10000]"),
        (["--param", "ORBIT_RADIUS=20"], "unknown parameter 'ORBIT_RADIUS' (this SITL has"),
    ],
)
def test_bad_cli_arguments_exit_2_naming_the_problem(
    argv: list[str], reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from swarmlink.parts.vehicle.cli import main

    assert main([*argv, "--port", "0"]) == 2
    assert reason in capsys.readouterr().err
