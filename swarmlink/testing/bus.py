"""A CAN bus for a test, emulated MicaZ radios and the RF medium on it, and frame assertions.

The bus is a python-can-remote server on 127.0.0.1 in its own process (``swarmlink-radio bus``),
the one a swarm runs on, or a real interface (``socketcan:can0``) where one exists. The radios
and the medium are the radio host's classes (:class:`~swarmlink.parts.radio.loop.RadioLoop` over
:class:`~swarmlink.parts.radio.node.RadioNode` and :class:`~swarmlink.parts.radio.air.Air`),
served in a thread of the test process on a bus client of their own: the test can then place the
radios where it likes, and everything they say still crosses the real bus.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import can
import numpy as np

from swarmlink.adapters.can import Frame, decode, encode
from swarmlink.adapters.can.bus import open_bus, parse_spec, shutdown
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws.channel import ChannelParams, Medium
from swarmlink.parts.clock import WallClock
from swarmlink.parts.daemon import serve
from swarmlink.parts.radio import table53
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import RadioLoop, Router
from swarmlink.parts.radio.node import DEFAULT_LAW, NodeConfig, RadioNode, Role
from swarmlink.run.children import Child
from swarmlink.testing.processes import Processes

SYS_NET = Path("/sys/class/net")
JOIN_S = 10.0  # a radio thread stops within one wait of its loop; this bounds a stuck one


class BusUnavailableError(RuntimeError):
    """The bus asked for does not exist on this machine (a test using it is skipped, not failed)."""


class CanBus:
    """A bus server (or a real interface), the spec other processes open it with, and clients.

    ``bus`` is this test's own client; :meth:`open` gives more, all shut down at :meth:`close`.
    """

    def __init__(self, processes: Processes, spec: str | None = None):
        self.server: Child | None = None
        if spec is None:
            self.server = processes.module("can-bus", "swarmlink.parts.radio", "bus", "--port", 0)
            spec = self.server.ready["bus"]
        else:
            interface, channel = parse_spec(spec)
            if interface == "socketcan" and not (SYS_NET / channel).exists():
                raise BusUnavailableError(f"bus {spec!r}: no network interface {channel!r} here")
        self.spec = spec
        self._clients: list[can.BusABC] = []
        self.bus = self.open()

    def open(self, receive: Sequence[str] | None = None) -> can.BusABC:
        """Another client; ``receive`` names the DBC frames it reads (None: all, (): none)."""
        client = open_bus(self.spec, receive=receive)
        self._clients.append(client)
        return client

    def close(self) -> None:
        for client in reversed(self._clients):
            shutdown(client)
        if self.server is not None:
            self.server.stop()


class Radios:
    """Emulated CC2420 radios and the RF medium between them, served on ``bus_spec``.

    Node ``node_ids[i]`` starts at ``positions_m[i]`` (metres, the scenario's local ENU frame);
    :meth:`move` sends RADIO_POSITION on the bus, as a unit's agent does.
    """

    def __init__(
        self,
        bus_spec: str,
        configs: Sequence[NodeConfig],
        channel: ChannelParams = table53.STATIC,
        positions_m: Sequence[Sequence[float]] | np.ndarray | None = None,
        seed: int = 0,
    ):
        if not configs:
            raise ParameterError("radios: expected at least one node")
        ids = [c.node_id for c in configs]
        n = len(ids)
        if positions_m is None:  # a line 10 m apart: neighbours hear each other at about -79 dBm
            positions_m = [(10.0 * k, 0.0, 0.0) for k in range(n)]
        pos = np.asarray(positions_m, dtype=float)
        if pos.shape not in ((n, 2), (n, 3)):
            raise ParameterError(f"radios: positions_m has shape {pos.shape}, expected ({n}, 3)")
        self.nodes = [RadioNode(c) for c in configs]
        self.air = Air(ids, pos, Medium(n, channel, np.random.default_rng(seed)))
        self.node_ids = ids
        self._loop = RadioLoop(Router([*self.nodes, self.air]), open_bus(bus_spec), WallClock(),
                               bus_name=f"bus {bus_spec}")
        self._sender = open_bus(bus_spec, receive=())
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._serve, name="swarmlink-radios", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            serve(self._loop, self._stop.is_set)
        except BaseException as err:  # reported by :meth:`check` and :meth:`close`
            self._error = err

    @property
    def positions_m(self) -> np.ndarray:
        """Where the medium has the radios now (a copy)."""
        return self.air.positions_m.copy()

    def move(self, node_id: int, x_m: float, y_m: float, z_m: float = 0.0) -> None:
        """Tell the medium over the bus that ``node_id`` is now at (x, y, z)."""
        if node_id not in self.node_ids:
            raise ParameterError(f"radios: no node {node_id} (have {self.node_ids})")
        self._sender.send(encode("RADIO_POSITION", node_id, x_m=x_m, y_m=y_m, z_m=z_m))

    def check(self) -> None:
        """Raise what stopped the radios' loop, if anything did."""
        if self._error is not None:
            raise RuntimeError(f"the radios' loop stopped: {self._error!r}") from self._error

    def close(self) -> None:
        self._stop.set()
        self._thread.join(JOIN_S)
        self._loop.close()
        shutdown(self._sender)
        if self._thread.is_alive():
            raise RuntimeError(f"the radios' thread did not stop within {JOIN_S:g} s")
        self.check()


def node_configs(
    n: int, law: str | None = None, role: Role | str = Role.PEER, first_id: int = 1,
    **node: float | int,
) -> list[NodeConfig]:
    """``n`` radios ``first_id``.. of one role and law (the role's default law when None);
    ``node`` sets any other :class:`NodeConfig` field (``r_t_dbm``, ``period_s``, ``server_id``)."""
    role = Role(role)
    return [NodeConfig(node_id=first_id + k, role=role, law=law or DEFAULT_LAW[role], **node)  # type: ignore[arg-type]
            for k in range(n)]


def assert_frames(
    bus: can.BusABC,
    name: str,
    within_s: float = 5.0,
    where: Callable[[Frame], bool] = lambda f: True,
    count: int = 1,
) -> list[Frame]:
    """The first ``count`` frames of DBC message ``name`` read on ``bus`` within ``within_s`` (wall
    seconds) that satisfy ``where``; otherwise AssertionError saying what was seen instead."""
    got: list[Frame] = []
    seen: Counter[str] = Counter()
    rejected = 0
    end = time.monotonic() + within_s
    while len(got) < count and (left := end - time.monotonic()) > 0:
        msg = bus.recv(timeout=min(left, 0.2))
        if msg is None:
            continue
        try:
            f = decode(msg)
        except ProtocolError:
            seen["(undecodable)"] += 1
            continue
        seen[f.name] += 1
        if f.name != name:
            continue
        if where(f):
            got.append(f)
        else:
            rejected += 1
    if len(got) < count:
        others = ", ".join(f"{k} ×{v}" for k, v in seen.most_common()) or "nothing"
        raise AssertionError(
            f"{len(got)} of {count} {name} frames matching within {within_s:g} s "
            f"({rejected} {name} frames did not match); seen: {others}"
        )
    return got
