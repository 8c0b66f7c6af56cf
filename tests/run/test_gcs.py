"""A ground station on a running sitl swarm (``--gcs``): it sees every vehicle under its own
system id, takes unit 3 with a DO_REPOSITION, gives it back with AUTO, and the outcome says so."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.parts.vehicle.modes import FlightMode
from swarmlink.run.outputs import summary
from swarmlink.run.sitl import run_sitl

M = mavlink


class Station(threading.Thread):
    """A pymavlink station listening on 127.0.0.1 (as QGroundControl on 14550 does): it answers
    the router's address, takes ``unit`` once every vehicle is heard and that unit has flown
    ``take_s`` of sim time, and gives it back at ``give_s``. Stops by itself after ``limit_s``."""

    def __init__(self, n: int, unit: int, target: tuple[float, float], take_s: float,
                 give_s: float, limit_s: float = 240.0):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.n, self.unit, self.target, self.take_s, self.give_s = n, unit, target, take_s, give_s
        self.limit_s, self.enc, self.parser = limit_s, Encoder(255, 190), DatagramParser()
        self.heartbeats: set[int] = set()
        self.acks: list[tuple[int, int, int]] = []  # (vehicle, command, result)
        self.modes: list[int] = []  # unit's custom_mode as its heartbeats say
        self.stop = threading.Event()

    def run(self) -> None:
        end, router, taken, given = time.monotonic() + self.limit_s, None, False, False
        while not self.stop.is_set() and time.monotonic() < end:
            try:
                data, router = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for msg in self.parser.feed(data):
                src, kind = msg.get_srcSystem(), msg.get_type()
                if kind == "HEARTBEAT":
                    self.heartbeats.add(src)
                    if src == self.unit:
                        self.modes.append(msg.custom_mode)
                elif kind == "COMMAND_ACK":
                    self.acks.append((src, msg.command, msg.result))
                elif kind == "GLOBAL_POSITION_INT" and src == self.unit:
                    t_s = msg.time_boot_ms / 1000.0
                    if not taken and t_s >= self.take_s and len(self.heartbeats) == self.n:
                        lat, lon = self.target
                        self._send(router, M.MAVLink_command_int_message(
                            self.unit, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                            M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                            M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0, round(lat * 1e7),
                            round(lon * 1e7), 50.0))
                        taken = True
                    elif taken and not given and t_s >= self.give_s:
                        self._send(router, M.MAVLink_command_long_message(
                            self.unit, 1, M.MAV_CMD_DO_SET_MODE, 0,
                            M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(FlightMode.AUTO), 0, 0, 0,
                            0, 0))
                        given = True

    def _send(self, addr, msg) -> None:
        self.sock.sendto(self.enc.pack(msg), addr)


@pytest.mark.slow
def test_a_station_on_the_gcs_port_sees_every_vehicle_and_takes_one(tmp_path: Path, scenario_text):
    scn_file = tmp_path / "small.toml"
    scn_file.write_text(scenario_text(units__alt_m="90.0", units="4", freeze_alt_m="15.0",
                                      speedup="4.0"))
    scn = scenario.load(scn_file)
    centre = scn.contours()[0].centroid
    lat, lon, _ = scn.origin.to_geodetic(centre.real, centre.imag, 0.0)
    station = Station(4, 3, (float(lat), float(lon)), take_s=20.0, give_s=60.0)
    station.start()
    try:
        result = run_sitl(scn, tmp_path / "run", progress=False,
                          gcs=[f"udp:127.0.0.1:{station.port}"])
    finally:
        station.stop.set()
        station.join(5.0)
    # every vehicle's stream under its own system id, through the one port
    assert station.heartbeats == {1, 2, 3, 4}
    # the command went to unit 3 alone, which took it and said GUIDED, then AUTO again
    assert (3, M.MAV_CMD_DO_REPOSITION, M.MAV_RESULT_ACCEPTED) in station.acks
    assert (3, M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED) in station.acks
    ours = (M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_DO_SET_MODE)  # the station sees every ACK a
    assert {v for v, c, _ in station.acks if c in ours} == {3}  # vehicle sends: SIM_STEP's too
    assert FlightMode.GUIDED in station.modes and station.modes[-1] != FlightMode.GUIDED
    units = result["units"]
    (span,) = units[2]["hand_flown"]
    assert span["by"] == 255 and span["modes"] == ["GUIDED"]
    assert 20.0 <= span["from_s"] < span["to_s"] and span["to_s"] >= 60.0
    assert all(u["hand_flown"] == [] for k, u in enumerate(units) if k != 2)
    events = [(e["unit"], e["event"]) for e in result["events"] if "hand" in e["event"]]
    assert events == [(3, "hand_flown"), (3, "handed_back")]
    # meanwhile the vehicle refused its own agent's setpoints, and said why
    assert result["rejected"]["sitl"]["setpoint_not_in_control"] > 0
    assert "unit 3 was flown by ground station 255" in summary(scn, result, tmp_path, scn.mode)


@pytest.mark.parametrize(("args", "says"), [
    (["--gcs", "udp:127.0.0.1:14550"], "add --mode sitl"),
    (["--mode", "sitl", "--gcs", "udp:127.0.0.1"], "expected udp:HOST:PORT"),
])
def test_gcs_needs_sitl_mode_and_a_udp_address(tmp_path: Path, args, says) -> None:
    r = subprocess.run([sys.executable, "-m", "swarmlink", "run", "--out", str(tmp_path / "r"),
                        *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and says in r.stderr and not (tmp_path / "r").exists()
