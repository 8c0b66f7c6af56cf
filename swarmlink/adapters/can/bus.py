"""Bus factory over python-can configuration, and the loopback bus server.

A bus is named by one string, ``interface:channel``:

* ``virtual:NAME`` — python-can's in-process virtual bus (one process, tests);
* ``remote:127.0.0.1:PORT`` (or ``remote:ws://127.0.0.1:PORT/``) — python-can-remote across
  processes through the server that :func:`make_server` starts (``swarmlink-radio bus``);
* ``socketcan:can0`` — a real or vcan interface where the host has SocketCAN.

python-can-remote was chosen because it is a plain python-can interface (``interface="remote"``,
registered by its entry point), its server is a stdlib HTTP/WebSocket server we can bind to
127.0.0.1 with an OS-chosen port, and the server fans frames out through python-can's own virtual
bus, so every client sees every other client's frames and never its own, as on a wire.

Fast mode's buses are :class:`MemoryCanNetwork`'s: the same wire semantics in one thread, in send
order, without the virtual bus's copy of every frame for every receiver.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Sequence

import can
from can_remote import RemoteServer
from can_remote.protocol import RemoteProtocolBase
from can_remote.server import ClientRequestHandler, RemoteServerError, RemoteServerProtocol
from can_remote.websocket import WebSocket, WebsocketClosed, get_accept_key

from swarmlink.adapters.can import FRAME_ID_MASK, frame_id
from swarmlink.errors import ParameterError

INTERFACES = ("virtual", "remote", "socketcan")
log = logging.getLogger(__name__)
SERVER_CHANNEL = "swarmlink"  # the server-side virtual channel every remote client joins
LOOPBACK = "127.0.0.1"
# What a bus raises when its transport goes away (server killed, socket reset): the peer is dead
TRANSPORT_ERRORS: tuple[type[Exception], ...] = (OSError, can.CanError, WebsocketClosed)


def parse_spec(spec: str) -> tuple[str, str]:
    """Split ``interface:channel``; raises ParameterError naming what was expected."""
    interface, sep, channel = spec.partition(":")
    if not sep or not channel or interface not in INTERFACES:
        raise ParameterError(
            f"bus {spec!r}: expected 'virtual:NAME', 'remote:127.0.0.1:PORT' or 'socketcan:IFACE'"
        )
    if interface == "remote" and "://" not in channel:
        channel = f"ws://{channel}/"
    return interface, channel


def open_bus(spec: str, receive: Sequence[str] | None = None) -> can.BusABC:
    """Open the python-can bus named by ``spec`` (see the module docstring).

    ``receive`` names the DBC frames this client reads (any source node); ``()`` reads none and
    None everything. They become python-can ``can_filters``, which a remote client hands to the
    server, so frames nobody asked for never cross the socket: with N radios the mesh sends ~3N
    frames per packet, and N agents that only send had every one of them encoded and pushed to
    them.
    """
    interface, channel = parse_spec(spec)
    filters = None if receive is None else receive_filters(receive)
    try:
        return can.Bus(interface=interface, channel=channel, can_filters=filters)
    except (OSError, can.CanError) as err:
        raise can.CanInitializationError(f"bus {spec!r}: cannot open: {err}") from err


def shutdown(bus: can.BusABC) -> None:
    """Close a bus whose server may be gone: a dead socket is not an error at shutdown."""
    try:
        bus.shutdown()
    except TRANSPORT_ERRORS:
        # python-can-remote closes its socket only on the server's close frame, which a dead
        # server never sends: close it here, or every lost bus leaks a descriptor
        ws = getattr(getattr(bus, "remote_protocol", None), "_ws", None)
        sock = getattr(ws, "socket", None)
        if sock is not None:
            sock.close()
        can.BusABC.shutdown(bus)  # mark it shut, or its __del__ retries on the dead socket


def receive_filters(names: Sequence[str]) -> list[dict[str, int | bool]]:
    """python-can filters that pass DBC frames ``names`` from every node and nothing else."""
    if not names:  # node ID 0 is reserved, so this matches no frame that can be sent
        return [{"can_id": frame_id("RADIO_CONFIG", 1) & FRAME_ID_MASK, "can_mask": 0x1FFFFFFF,
                 "extended": True}]
    return [
        {"can_id": frame_id(n, 1) & FRAME_ID_MASK, "can_mask": FRAME_ID_MASK, "extended": True}
        for n in names
    ]


class _NoPeriodicProtocol(RemoteServerProtocol):
    """A client's connection that takes frames but no ``periodic_start``: python-can-remote would
    run a send task at any period a client asks (1 µs: 178 286 frames in 6 s), and no node of
    ours sends periodically through the server. The client gets an error event; it is logged.

    Its bus is one of the server's :class:`MemoryCanNetwork`, with the client's filters applied
    on delivery: on python-can's virtual bus every client's thread woke for every frame to drop
    it in software (52 clients with 50 units: a third of a core in the server alone)."""

    refused = 0

    def __init__(self, wire: MemoryCanNetwork, websocket: WebSocket):
        # RemoteServerProtocol.__init__ with the bus from ``wire``: the bus request's config
        # carries the client's can_filters
        RemoteProtocolBase.__init__(self, websocket)
        event = self.recv()
        if not isinstance(event, dict) or event.get("type") != "bus_request":
            raise RemoteServerError("Client did not send a bus request")
        self.config = dict(event["payload"]["config"])
        self.bus = wire.bus(can_filters=self.config.get("can_filters"))
        self.send_bus_response(self.bus.channel_info)
        self.running = True
        self._send_tasks: dict[int, object] = {}
        self._send_thread = threading.Thread(target=self._send_to_client, daemon=True)

    def recv(self, timeout: float | None = None) -> object:
        event = super().recv(timeout)
        kind = event.get("type") if isinstance(event, dict) else None
        if kind == "periodic_start":
            type(self).refused += 1
            log.warning("bus server: periodic_start from a client refused (%d so far)",
                        type(self).refused)
            self.send_error("periodic_start is refused by this bus server; send frames yourself")
            return None  # the server's receive loop skips it
        if kind == "periodic_stop":  # of a task never started: python-can-remote would raise
            return None
        return event


class _Handler(ClientRequestHandler):
    def start_websocket(self) -> None:
        """python-can-remote's own handshake, with :class:`_NoPeriodicProtocol` for the client."""
        self.send_response(101)
        self.send_header("Upgrade", "WebSocket")
        self.send_header("Connection", "Upgrade")
        self.send_header("Sec-WebSocket-Accept", get_accept_key(self.headers["Sec-WebSocket-Key"]))
        offered = [p.strip() for p in self.headers.get("Sec-WebSocket-Protocol", "can.json.v1")
                   .split(",")]
        chosen = "can.binary+json.v1" if "can.binary+json.v1" in offered else "can.json.v1"
        self.send_header("Sec-WebSocket-Protocol", chosen)
        self.end_headers()
        protocol = _NoPeriodicProtocol(self.server.wire, WebSocket(None, chosen, sock=self.request))
        self.server.clients.append(protocol)
        try:
            protocol.run()
        finally:
            self.server.clients.remove(protocol)


def make_server(host: str = LOOPBACK, port: int = 0) -> RemoteServer:
    """A python-can-remote server (not yet serving) bound to host:port; port 0 = OS-chosen.

    Read the bound port from ``server.server_port``; run it with ``serve_forever()``. Clients may
    not start periodic send tasks on it (:class:`_NoPeriodicProtocol`).
    """
    if not (0 <= port <= 65535):
        raise ParameterError(f"port={port}: expected 0..65535")
    server = RemoteServer(host, port, channel=SERVER_CHANNEL, interface="virtual")
    server.RequestHandlerClass = _Handler
    server.wire = MemoryCanNetwork()  # what the clients' buses are on (_NoPeriodicProtocol)
    return server


def remote_spec(port: int, host: str = LOOPBACK) -> str:
    """The ``open_bus`` spec of a server at host:port."""
    return f"remote:{host}:{port}"


class MemoryCanNetwork:
    """python-can buses in one process that hear each other as on a wire, never their own frames.

    Delivery is immediate and in send order, so one thread stepping its buses is deterministic;
    each bus's ``can_filters`` apply on delivery, and frames are shared, not copied (nothing of
    ours changes a frame once sent).
    """

    def __init__(self) -> None:
        self._buses: list[MemoryBus] = []
        #: (arbitration id, extended) -> the buses whose filters pass it: filters read only these
        #: two, and N agents' buses that read nothing cost N filter checks per frame otherwise
        self._routes: dict[tuple[int, bool], list[MemoryBus]] = {}
        self._lock = threading.Lock()  # the bus server's clients send from their own threads

    def bus(self, receive: Sequence[str] | None = None,
            can_filters: list | None = None) -> MemoryBus:
        """A new bus on this wire; ``receive`` names the DBC frames it reads, as in
        :func:`open_bus` (or python-can ``can_filters``; neither: every frame)."""
        bus = MemoryBus(self, can_filters if receive is None else receive_filters(receive))
        with self._lock:
            self._buses.append(bus)
            self._routes.clear()
        return bus

    def _deliver(self, sender: MemoryBus, msg: can.Message) -> None:
        key = (msg.arbitration_id, msg.is_extended_id)
        buses = self._routes.get(key)
        if buses is None:
            with self._lock:
                buses = self._routes[key] = [b for b in self._buses if b._matches_filters(msg)]
        for bus in buses:
            if bus is not sender:
                bus._put(msg)

    def _reroute(self) -> None:
        with self._lock:
            self._routes.clear()

    def _leave(self, bus: MemoryBus) -> None:
        with self._lock:
            if bus in self._buses:
                self._buses.remove(bus)
                self._routes.clear()


class MemoryBus(can.BusABC):
    """One client of a :class:`MemoryCanNetwork` (python-can's backend hooks filled in)."""

    def __init__(self, network: MemoryCanNetwork, can_filters: list | None):
        self._network = network
        self._queue: deque[can.Message] = deque()
        self._cond = threading.Condition()
        super().__init__(channel="memory", can_filters=can_filters)
        self.channel_info = "swarmlink in-memory CAN"

    def _apply_filters(self, filters: object) -> None:
        self._network._reroute()  # BusABC keeps them; the network matches them on delivery

    def _put(self, msg: can.Message) -> None:
        with self._cond:
            self._queue.append(msg)
            self._cond.notify_all()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._is_shutdown:
            raise can.CanOperationError("recv on a shut-down memory bus")
        with self._cond:
            if not self._queue and timeout != 0:
                self._cond.wait_for(lambda: bool(self._queue), timeout=timeout)
            return (self._queue.popleft() if self._queue else None), True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError("send on a shut-down memory bus")
        self._network._deliver(self, msg)

    def shutdown(self) -> None:
        self._network._leave(self)
        super().shutdown()
