"""Helpers every layer's tests share: scenario texts and MAVLink datagrams. Real processes, buses,
SITLs and ground stations come from swarmlink's own pytest plugin (docs/testing.md)."""

from __future__ import annotations

import re
from collections.abc import Callable
from importlib import resources

import can
import pytest

from swarmlink import scenario
from swarmlink.adapters.can import MEDIUM_NODE_ID, encode
from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.messages import GlobalPosition
from swarmlink.laws.geo import LocalFrame

M = mavlink
pytest_plugins = ["pytester"]  # the plugin's own tests run pytest on test files of a user's
DEFAULT_TOML = resources.files("swarmlink").joinpath("data/default_scenario.toml").read_text()
DEFAULT_FRAME = scenario.default().origin


# --- scenarios --------------------------------------------------------------------------------------
def _scenario_text(**subs: str) -> str:
    """``key=value`` replaces the first ``key = ...`` line; ``table__key`` the first after
    ``[table]`` (``alt_m`` is both the origin's ground and the units' release altitude, so a bare
    key that names more than one line is refused rather than replaced in the wrong table)."""
    text = DEFAULT_TOML
    for key, value in subs.items():
        table, _, name = key.rpartition("__")
        line = re.compile(rf"(?m)^{name} = [^#\n]*")
        if table:
            start = text.index(f"\n[{table}]")
        else:
            found = len(line.findall(text))
            assert found == 1, f"{key}: {found} lines; in more than one table, say table__{key}"
            start = 0
        rest, n = line.subn(f"{name} = {value} ", text[start:], count=1)
        assert n == 1, key
        text = text[:start] + rest
    return text


@pytest.fixture(scope="session")
def scenario_text() -> Callable[..., str]:
    """The default scenario with some ``key = value`` lines replaced (key -> new value text)."""
    return _scenario_text


@pytest.fixture(scope="session")
def small_scenario() -> Callable[..., scenario.Scenario]:
    """A short run: the default field, 5 units released at 160 m, a freeze at 15 m (about 245
    sim s; high enough to switch stage by evidence, inside the area at 71 s: from 120 m the
    fallback switches them first, at the area's edge, and from 80 m some 250 m short of it)."""

    def make(**subs: str) -> scenario.Scenario:
        base = {"units__alt_m": "160.0", "units": "5", "freeze_alt_m": "15.0",
                "time_limit_s": "400.0"}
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


# --- CAN -------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def rssi_frame() -> Callable[..., can.Message]:
    """The medium's RADIO_RSSI verdict on ``tx``'s data packet at ``rx``."""

    def make(tx: int, rx: int, delivered: bool = True, rssi_dbm: float = -70.0) -> can.Message:
        return encode("RADIO_RSSI", MEDIUM_NODE_ID, receiver=rx, transmitter=tx, seq=1,
                      kind="data", delivered="delivered" if delivered else "lost", lqi=100,
                      rssi_dbm=rssi_dbm, cir_db=10.0)

    return make


@pytest.fixture(scope="session")
def parse_datagrams() -> Callable[[list[bytes]], list]:
    """Every message of some datagrams, through one parser as a peer would read them."""

    def parse(datagrams: list[bytes]) -> list:
        p = DatagramParser()
        return [m for d in datagrams for m in p.feed(d)]

    return parse
