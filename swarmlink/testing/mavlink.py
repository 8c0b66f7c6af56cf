"""Glider SITLs for a test, a pymavlink station on one, and a controller daemon against it.

The station's waits follow ArduPilot's autotest (``wait_altitude``, ``wait_position_within``,
``wait_message``): their timeouts are in the vehicle's seconds, read off ``time_boot_ms``, with a
wall-clock bound so a dead vehicle fails the test instead of hanging it. On a lock-stepped SITL
the waits drive its clock (``MAV_CMD_SIM_STEP``, 0.1 s at a time), so a test runs as fast as the
machine allows and gives the same answer on a loaded one.
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink import mavutil

from swarmlink.adapters.mavlink.codec import SIGNING_ENV, Signing, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP
from swarmlink.laws.geo import LocalFrame
from swarmlink.parts.vehicle.airframe import InitialState
from swarmlink.run.children import Child
from swarmlink.testing.processes import Processes

M = mavlink
WAIT_S = 20.0  # wall seconds a reply may take on a loaded 2-core machine; never asserted as a speed
STEP_S = 0.1  # a lock-stepped wait advances the vehicle this far per step (its stream's period)
GCS_SYSTEM, GCS_COMPONENT = 255, 190  # MAVProxy's ids

Cond = Callable[[mavlink.MAVLink_message], bool]


class Station:
    """pymavlink as a ground station on a vehicle (``udpout``: it says hello first)."""

    def __init__(
        self, port: int, host: str = "127.0.0.1", source_system: int = GCS_SYSTEM,
        source_component: int = GCS_COMPONENT, target_system: int = 1, lockstep: bool = False,
        speedup: float = 1.0, signing: Signing | None = None,
    ):  # fmt: skip
        # MAVLink 2, as MAVProxy speaks by default: pymavlink picks its wire version from the
        # environment, and MAVLink 1 cannot carry a signature
        os.environ.setdefault("MAVLINK20", "1")
        mavutil.set_dialect("common")
        self.conn = mavutil.mavlink_connection(
            f"udpout:{host}:{port}", source_system=source_system,
            source_component=source_component, dialect="common",
        )  # fmt: skip
        if signing is not None:  # pymavlink's own signing, as MAVProxy's "signing setup" does
            self.conn.setup_signing(signing.key, sign_outgoing=True, link_id=signing.link_id)
        self.target_system, self.lockstep, self.speedup = target_system, lockstep, speedup
        self.sim_time_s: float | None = None  # the vehicle's latest time_boot_ms, in seconds
        self._inbox: deque[mavlink.MAVLink_message] = deque()  # read while stepping, not yet waited for
        self.hello()

    def hello(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _recv(self, timeout_s: float) -> mavlink.MAVLink_message | None:
        if self._inbox:
            return self._inbox.popleft()
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is not None:
            self._note_time(msg)
        return msg

    def _note_time(self, msg: mavlink.MAVLink_message) -> None:
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is not None and msg.get_srcSystem() == self.target_system:
            self.sim_time_s = max(self.sim_time_s or 0.0, t_ms / 1000.0)

    def wait_message(
        self, kind: str, cond: Cond = lambda m: True, timeout_s: float = 60.0,
        resend: Callable[[], None] | None = None, drive: bool | None = None,
    ) -> mavlink.MAVLink_message:  # fmt: skip
        """The next ``kind`` message that satisfies ``cond`` within ``timeout_s`` of the vehicle's
        time. ``resend`` repeats a request every 0.5 s, as the command protocol does when a
        datagram is lost; ``drive`` (default: on a lock-stepped vehicle) steps its clock meanwhile."""
        drive = self.lockstep if drive is None else drive
        t0 = self.sim_time_s
        wall_end = time.monotonic() + max(WAIT_S, 3.0 * timeout_s / self.speedup)
        last_hello = time.monotonic()
        while time.monotonic() < wall_end:
            if self.sim_time_s is not None and t0 is not None and self.sim_time_s - t0 > timeout_s:
                break
            if drive and not self._inbox:
                self.step_to((self.sim_time_s or 0.0) + STEP_S)
            msg = self._recv(0.05 if drive else 0.5)
            if msg is not None and msg.get_type() == kind and cond(msg):
                return msg
            if time.monotonic() - last_hello >= 0.5:
                if resend is not None:
                    resend()
                self.hello()
                last_hello = time.monotonic()
        raise AssertionError(
            f"no {kind} as asked within {timeout_s:g} s of the vehicle's time "
            f"(it is at {self.sim_time_s} s)"
        )

    def wait_altitude(self, lo_m: float, hi_m: float, timeout_s: float = 60.0,
                      relative: bool = True) -> mavlink.MAVLink_message:
        """GLOBAL_POSITION_INT with the altitude in [lo_m, hi_m] (above home, or MSL)."""

        def inside(m: mavlink.MAVLink_message) -> bool:
            alt = (m.relative_alt if relative else m.alt) / 1000.0
            return lo_m <= alt <= hi_m

        return self.wait_message("GLOBAL_POSITION_INT", inside, timeout_s)

    def wait_position_within(self, lat_deg: float, lon_deg: float, radius_m: float,
                             timeout_s: float = 60.0) -> mavlink.MAVLink_message:
        """GLOBAL_POSITION_INT within ``radius_m`` (horizontal) of the point."""
        frame = LocalFrame(lat_deg, lon_deg, 0.0)

        def near(m: mavlink.MAVLink_message) -> bool:
            e, n, _ = frame.to_local(m.lat / 1e7, m.lon / 1e7, 0.0)
            return math.hypot(float(e), float(n)) <= radius_m

        return self.wait_message("GLOBAL_POSITION_INT", near, timeout_s)

    def command(self, cmd: int, *params: float, target: int | None = None) -> mavlink.MAVLink_message:
        """COMMAND_LONG until its COMMAND_ACK comes back."""
        p = [*params, *[0.0] * (7 - len(params))]
        tgt = self.target_system if target is None else target

        def send() -> None:
            self.conn.mav.command_long_send(tgt, 1, cmd, 0, *p)

        send()
        return self.wait_message("COMMAND_ACK", lambda m: m.command == cmd, WAIT_S,
                                 resend=send, drive=False)

    def step_to(self, t_s: float, target: int | None = None) -> list[mavlink.MAVLink_message]:
        """Lock-step the vehicle to ``t_s``: SIM_STEP until its ACK (a barrier); returns what came
        meanwhile, which the waits also see."""
        tgt = self.target_system if target is None else target
        seen: list[mavlink.MAVLink_message] = []
        end = time.monotonic() + WAIT_S
        while time.monotonic() < end:
            self.conn.mav.command_long_send(tgt, 1, MAV_CMD_SIM_STEP, 0, t_s, 0, 0, 0, 0, 0, 0)
            stop = time.monotonic() + 0.5
            while time.monotonic() < stop:
                m = self.conn.recv_match(blocking=True, timeout=0.1)
                if m is None:
                    continue
                self._note_time(m)
                if (m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_SIM_STEP
                        and m.target_system in (0, self.conn.mav.srcSystem)):
                    if m.result != M.MAV_RESULT_ACCEPTED:
                        raise AssertionError(f"SIM_STEP({t_s}) refused: result {m.result}")
                    return seen
                seen.append(m)
                self._inbox.append(m)
        raise AssertionError(f"no ACK for SIM_STEP({t_s}) within {WAIT_S:g} s")

    def close(self) -> None:
        self.conn.close()


@dataclass
class Sitl:
    """A glider SITL process: where to reach it, and a connected station (None if not asked)."""

    child: Child
    address: tuple[str, int]
    system_id: int
    station: Station | None

    @property
    def url(self) -> str:
        """What pymavlink, MAVProxy (``--master``) and MAVSDK's ``udpout://`` connect to."""
        return f"udpout:{self.address[0]}:{self.address[1]}"

    def close(self) -> None:
        if self.station is not None:
            self.station.close()
        self.child.stop()


def start_sitl(
    processes: Processes,
    lockstep: bool = False,
    speedup: float = 1.0,
    instance: int = 0,
    release: InitialState | None = None,
    out: Sequence[str] = (),
    args: Sequence[object] = (),
    station: bool = True,
    signing_passphrase: str | None = None,
) -> Sitl:
    """``swarmlink-sitl`` on an OS-chosen port (system id ``instance + 1``), released at
    ``release`` (the SITL's default spot when None); ``out`` adds ``--out udp:HOST:PORT`` streams
    and ``args`` any other flag of the command. ``signing_passphrase``: the SITL signs and
    requires MAVLink 2 signatures with that key, and so does its station."""
    argv: list[object] = ["--port", 0, "--instance", instance, "--speedup", speedup]
    if lockstep:
        argv.append("--lockstep")
    if release is not None:
        argv += ["--lat", release.lat_deg, "--lon", release.lon_deg, "--alt-m", release.alt_m,
                 "--terrain-alt-m", release.terrain_alt_m, "--heading-deg", release.heading_deg,
                 "--airspeed-m-s", release.airspeed_m_s]
    for o in out:
        argv += ["--out", o]
    env = None if signing_passphrase is None else {**os.environ, SIGNING_ENV: signing_passphrase}
    child = processes.module("sitl", "swarmlink.parts.vehicle", *argv, *args, env=env)
    address = child.ready.address("udp")
    sysid = int(child.ready["sysid"])
    signing = None if signing_passphrase is None else Signing.from_passphrase(signing_passphrase)
    st = (Station(address[1], address[0], target_system=sysid, lockstep=lockstep, speedup=speedup,
                  signing=signing) if station else None)
    return Sitl(child, address, sysid, st)


def start_agent(
    processes: Processes,
    vehicle: tuple[str, int],
    unit: int = 0,
    scenario: str = "default",
    hub: tuple[str, int] | None = None,
    bus: str | None = None,
    args: Sequence[object] = (),
) -> Child:
    """``swarmlink-agent``: unit ``unit`` of ``scenario`` (a TOML path or "default") flying the
    vehicle at ``vehicle``; ``args`` adds e.g. ``--units``, ``--speedup`` or ``--tracks``."""
    argv: list[object] = ["--scenario", scenario, "--unit", unit,
                          "--vehicle", f"{vehicle[0]}:{vehicle[1]}"]
    if hub is not None:
        argv += ["--hub", f"{hub[0]}:{hub[1]}"]
    if bus is not None:
        argv += ["--bus", bus]
    return processes.module("agent", "swarmlink.parts.agent", *argv, *args)
