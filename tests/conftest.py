"""Helpers every layer's tests share: scenario texts, MAVLink datagrams, real child processes and a
pymavlink ground station. Each starts real components on 127.0.0.1 and cleans up after itself."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP, GlobalPosition
from swarmlink.laws.geo import LocalFrame
from swarmlink.run.children import Child, python_module

M = mavlink
WAIT_S = 20.0  # generous real-time bound for a loaded 2-core machine; never asserted as a speed
DEFAULT_TOML = resources.files("swarmlink").joinpath("data/default_scenario.toml").read_text()
DEFAULT_FRAME = scenario.default().origin


# --- scenarios --------------------------------------------------------------------------------------
def _scenario_text(**subs: str) -> str:
    text = DEFAULT_TOML
    for key, value in subs.items():
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text, count=1)
        assert n == 1, key
    return text


@pytest.fixture(scope="session")
def scenario_text() -> Callable[..., str]:
    """The default scenario with some ``key = value`` lines replaced (key -> new value text)."""
    return _scenario_text


@pytest.fixture(scope="session")
def small_scenario() -> Callable[..., scenario.Scenario]:
    """A short run: the default field, 5 units released at 80 m, a freeze at 15 m."""

    def make(**subs: str) -> scenario.Scenario:
        base = {"alt_m": "80.0", "units": "5", "freeze_alt_m": "15.0", "time_limit_s": "400.0"}
        return scenario.loads(_scenario_text(**{**base, **subs}), "small.toml")

    return make


# --- MAVLink ---------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def position_datagram() -> Callable[..., bytes]:
    """GLOBAL_POSITION_INT from ``sysid`` at local (east, north) of ``frame`` (the default's)."""

    def make(sysid: int, east_m: float, north_m: float, alt_m: float = 150.0, t_ms: int = 0,
             frame: LocalFrame = DEFAULT_FRAME) -> bytes:
        lat, lon, _ = frame.to_geodetic(east_m, north_m, 0.0)
        pos = GlobalPosition(t_ms, float(lat), float(lon), 0.0, alt_m, 10.0, 0.0, 0.0)
        return Encoder(sysid, 1).pack(pos.to_mavlink())

    return make


@pytest.fixture(scope="session")
def parse_datagrams() -> Callable[[list[bytes]], list]:
    """Every message of some datagrams, through one parser as a peer would read them."""

    def parse(datagrams: list[bytes]) -> list:
        p = DatagramParser()
        return [m for d in datagrams for m in p.feed(d)]

    return parse


class GroundStation:
    """pymavlink as a ground station on a SITL (``udpout``, hello first, MAVProxy's ids)."""

    def __init__(self, port: int, source_system: int = 255, source_component: int = 190):
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=source_system,
            source_component=source_component, dialect="common",
        )  # fmt: skip
        self.hello()

    def hello(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait_for(self, kind: str, cond: Callable = lambda m: True, timeout_s: float = WAIT_S,
                 resend: Callable[[], None] | None = None) -> M.MAVLink_message:
        """The next ``kind`` message that satisfies ``cond``; ``resend`` repeats the request every
        0.5 s, as the MAVLink command protocol does when a datagram is lost."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            msg = self.conn.recv_match(type=kind, blocking=True, timeout=0.5)
            if msg is not None and cond(msg):
                return msg
            if resend is not None:
                resend()
            self.hello()
        raise AssertionError(f"no {kind} within {timeout_s} s")

    def command(self, cmd: int, *params: float, target: int = 1) -> M.MAVLink_message:
        """COMMAND_LONG until its COMMAND_ACK comes back."""
        p = [*params, *[0.0] * (7 - len(params))]

        def send() -> None:
            self.conn.mav.command_long_send(target, 1, cmd, 0, *p)

        send()
        return self.wait_for("COMMAND_ACK", lambda m: m.command == cmd, resend=send)

    def step_to(self, t_s: float, target: int = 1) -> list:
        """Lock-step the SITL to ``t_s``: SIM_STEP until its ACK; everything received meanwhile."""
        seen: list = []
        end = time.monotonic() + WAIT_S
        while time.monotonic() < end:
            self.conn.mav.command_long_send(target, 1, MAV_CMD_SIM_STEP, 0, t_s, 0, 0, 0, 0, 0, 0)
            stop = time.monotonic() + 0.5
            while time.monotonic() < stop:
                m = self.conn.recv_match(blocking=True, timeout=0.1)
                if m is None:
                    continue
                seen.append(m)
                if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_SIM_STEP:
                    assert m.result == M.MAV_RESULT_ACCEPTED
                    return seen
        raise AssertionError(f"no ACK for SIM_STEP({t_s})")

    def close(self) -> None:
        self.conn.close()


@pytest.fixture(scope="session")
def ground_station() -> type[GroundStation]:
    return GroundStation


# --- child processes -------------------------------------------------------------------------------
class Children:
    """Real child processes, each up once its ready line is read; all stopped at teardown."""

    def __init__(self, log_dir: Path):
        self.log_dir, self.started = log_dir, []

    def start(self, name: str, argv: list[str]) -> Child:
        child = Child(name, argv, self.log_dir / f"{name}-{len(self.started)}.log")
        self.started.append(child)
        return child

    def sitl(self, *args: object) -> Child:
        """``swarmlink-sitl`` with these arguments."""
        return self.start("sitl", python_module("swarmlink.parts.vehicle", *args))

    def radio(self, *args: object) -> Child:
        """``swarmlink-radio`` with these arguments."""
        return self.start("radio", python_module("swarmlink.parts.radio", *args))

    def stop_all(self) -> None:
        for c in reversed(self.started):
            c.stop()


@pytest.fixture
def children(tmp_path: Path) -> Iterator[Children]:
    kids = Children(tmp_path)
    yield kids
    kids.stop_all()


@pytest.fixture(scope="module")
def module_children(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Children]:
    kids = Children(tmp_path_factory.mktemp("children"))
    yield kids
    kids.stop_all()
