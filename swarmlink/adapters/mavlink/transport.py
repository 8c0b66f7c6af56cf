"""Datagram transports behind one interface (python-can's shape: the base owns argument checks and
the timeout contract, a backend fills in ``_recv_internal`` and ``_send_internal``).

* :class:`UdpTransport` -- a real UDP socket, bound to 127.0.0.1 by default.
* :class:`MemoryTransport` -- an address on a :class:`MemoryHub`, in one process: fast mode's
  links between the same loops that sitl mode runs over UDP. It carries
  :class:`~swarmlink.adapters.mavlink.codec.Datagram` objects, parsed once however many ends
  they reach.

A send the network refuses is counted in ``send_errors`` and logged, never raised: a networked
process must not die because a listener went away. A datagram to an address nobody holds vanishes,
as on UDP.
"""

from __future__ import annotations

import collections
import logging
import math
import select
import socket
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable, Sequence
from typing import Self

from swarmlink.adapters.mavlink.codec import Datagram
from swarmlink.errors import ParameterError

log = logging.getLogger(__name__)

Address = Hashable  # ("127.0.0.1", 14550) for UDP, any hashable name on a MemoryHub
MAX_DATAGRAM_BYTES = 65535  # largest UDP payload (RFC 768 length field)


def parse_udp_url(url: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` (MAVProxy's output syntax) -> (host, port)."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] != "udp" or not parts[1]:
        raise ParameterError(f"expected udp:HOST:PORT, got {url!r}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ParameterError(f"port in {url!r} is not an integer") from None
    if not 1 <= port <= 65535:
        raise ParameterError(f"port in {url!r} must be in 1..65535")
    return parts[1], port


class Transport(ABC):
    """Moves whole datagrams between addresses."""

    def __init__(self) -> None:
        self.send_errors = 0
        self._closed = False

    @property
    @abstractmethod
    def local_address(self) -> Address:
        """Where peers reach this transport."""

    def recv(self, timeout_s: float | None = 0.0) -> tuple[bytes, Address] | None:
        """One datagram and its sender, or None when none came within ``timeout_s``
        (0: do not wait; None: wait forever)."""
        if timeout_s is not None and not (timeout_s >= 0.0 and not math.isnan(timeout_s)):
            raise ParameterError(f"timeout_s must be >= 0 or None, got {timeout_s!r}")
        if self._closed:
            raise ParameterError("recv on a closed transport")
        if timeout_s is not None and math.isinf(timeout_s):
            timeout_s = None
        return self._recv_internal(timeout_s)

    def send(self, data: bytes, address: Address) -> bool:
        """Send one datagram; False (counted, logged) if the network refused it."""
        if self._closed:
            raise ParameterError("send on a closed transport")
        try:
            self._send_internal(data if isinstance(data, bytes) else bytes(data), address)
        except OSError as err:
            self.send_errors += 1
            log.warning("send to %r failed: %s", address, err)
            return False
        return True

    def send_to_each(self, data: bytes, addresses: Sequence[Address]) -> int:
        """One datagram to each of ``addresses`` in their order (a hub's relay); how many the
        network took."""
        return sum(self.send(data, a) for a in addresses)

    def drain(self, limit: int) -> list[tuple[bytes, Address]]:
        """Up to ``limit`` datagrams that are waiting now, oldest first (a cap, so that a flood
        cannot starve the loop that reads them)."""
        out: list[tuple[bytes, Address]] = []
        while len(out) < limit and (item := self.recv(0.0)) is not None:
            out.append(item)
        return out

    @abstractmethod
    def wait(self, timeout_s: float) -> None:
        """Block until a datagram may be waiting or ``timeout_s`` real seconds have passed."""

    @abstractmethod
    def _recv_internal(self, timeout_s: float | None) -> tuple[bytes, Address] | None: ...

    @abstractmethod
    def _send_internal(self, data: bytes, address: Address) -> None: ...

    def close(self) -> None:
        self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class UdpTransport(Transport):
    """A UDP socket; ``port=0`` lets the OS choose (read it back from ``local_address``).
    ``receive_buffer_bytes``: the socket's receive buffer (SO_RCVBUF), for a reader that lets
    datagrams wait between its polls; the kernel caps it (Linux: ``net.core.rmem_max``)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0,
                 receive_buffer_bytes: int | None = None):
        super().__init__()
        if not 0 <= port <= 65535:
            raise ParameterError(f"port must be in 0..65535, got {port!r}")
        if receive_buffer_bytes is not None and receive_buffer_bytes <= 0:
            raise ParameterError(f"receive_buffer_bytes must be > 0, got {receive_buffer_bytes!r}")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if receive_buffer_bytes is not None:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
        try:
            self._sock.bind((host, port))
        except OSError as err:
            self._sock.close()
            raise ParameterError(f"cannot bind UDP {host}:{port}: {err}") from err
        self._sock.setblocking(False)

    @property
    def local_address(self) -> tuple[str, int]:
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int:
        return self._sock.fileno()

    def _recv_internal(self, timeout_s: float | None) -> tuple[bytes, Address] | None:
        while True:
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
                return data, (str(addr[0]), int(addr[1]))
            except BlockingIOError:
                pass
            except OSError as err:  # e.g. ICMP port unreachable reported on some platforms
                log.debug("recv error ignored: %s", err)
                continue
            if timeout_s == 0.0:
                return None
            ready, _, _ = select.select([self._sock], [], [], timeout_s)
            if not ready:
                return None
            timeout_s = 0.0

    def wait(self, timeout_s: float) -> None:
        select.select([self._sock], [], [], max(0.0, timeout_s))

    def _send_internal(self, data: bytes, address: Address) -> None:
        if not isinstance(address, tuple):
            raise ParameterError(f"a UDP address is a (host, port) tuple, got {address!r}")
        self._sock.sendto(data, address)

    def close(self) -> None:
        if not self._closed:
            self._sock.close()
        super().close()


Tap = Callable[[bytes, Address, Address], None]  # (datagram, source, destination)


class MemoryHub:
    """An in-memory datagram network: each address has a queue; delivery is immediate and ordered.

    ``tap`` sees every datagram sent (a recorder's view of links it has no socket on);
    ``undeliverable`` counts datagrams to addresses nobody holds (they vanish, as on UDP).
    """

    def __init__(self, tap: Tap | None = None) -> None:
        self._queues: dict[Address, collections.deque[tuple[bytes, Address]]] = {}
        # a plain lock taken in C for each datagram; the condition only when someone waits
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._waiting = 0
        self.tap = tap
        self.undeliverable = 0
        self._last = (b"", Datagram())  # the last bytes sent and their Datagram (sent on to many)

    def transport(self, address: Address) -> MemoryTransport:
        with self._lock:
            if address in self._queues:
                raise ParameterError(f"address {address!r} is already taken on this hub")
            self._queues[address] = collections.deque()
        return MemoryTransport(self, address)

    def _deliver(self, data: bytes, src: Address, dst: Address) -> None:
        self._deliver_each(data, src, (dst,))

    def _deliver_each(self, data: bytes, src: Address, dsts: Sequence[Address]) -> None:
        """``data`` to each of ``dsts`` in order, under one lock: a hub relays a datagram to
        tens of agents, and taking the lock per copy was a twentieth of a 100-unit step."""
        if type(data) is bytes:  # one Datagram for every end it reaches: parsed once
            raw, wrapped = self._last
            if data is not raw:
                self._last = raw, wrapped = data, Datagram(data)
            data = wrapped
        if self.tap is not None:
            for dst in dsts:
                self.tap(data, src, dst)
        item = (data, src)
        with self._lock:
            queues = self._queues
            for dst in dsts:
                queue = queues.get(dst)
                if queue is None:
                    self.undeliverable += 1
                else:
                    queue.append(item)
            if self._waiting:
                self._cond.notify_all()

    def _wait_for(self, queue: collections.deque, timeout_s: float | None) -> None:
        """Wait, holding the lock, until ``queue`` has something or ``timeout_s`` passed."""
        self._waiting += 1
        try:
            self._cond.wait_for(lambda: bool(queue), timeout=timeout_s)
        finally:
            self._waiting -= 1

    def _wait(self, address: Address, timeout_s: float) -> None:
        with self._lock:
            self._wait_for(self._queues[address], max(0.0, timeout_s))

    def _take(self, address: Address, timeout_s: float | None) -> tuple[bytes, Address] | None:
        with self._lock:
            queue = self._queues[address]
            if not queue and timeout_s != 0.0:
                self._wait_for(queue, timeout_s)
            return queue.popleft() if queue else None

    def _take_many(self, address: Address, limit: int) -> list[tuple[bytes, Address]]:
        with self._lock:
            queue = self._queues[address]
            return [queue.popleft() for _ in range(min(limit, len(queue)))]

    def _release(self, address: Address) -> None:
        with self._lock:
            self._queues.pop(address, None)


class MemoryTransport(Transport):
    """One address on a :class:`MemoryHub`; made by :meth:`MemoryHub.transport`."""

    def __init__(self, hub: MemoryHub, address: Address):
        super().__init__()
        self._hub = hub
        self._address = address

    @property
    def local_address(self) -> Address:
        return self._address

    def _recv_internal(self, timeout_s: float | None) -> tuple[bytes, Address] | None:
        return self._hub._take(self._address, timeout_s)

    def wait(self, timeout_s: float) -> None:
        self._hub._wait(self._address, timeout_s)

    def drain(self, limit: int) -> list[tuple[bytes, Address]]:
        if self._closed:
            raise ParameterError("recv on a closed transport")
        return self._hub._take_many(self._address, limit)

    def _send_internal(self, data: bytes, address: Address) -> None:
        self._hub._deliver(data, self._address, address)

    def send_to_each(self, data: bytes, addresses: Sequence[Address]) -> int:
        if self._closed:
            raise ParameterError("send on a closed transport")
        self._hub._deliver_each(data if isinstance(data, bytes) else bytes(data), self._address,
                                addresses)
        return len(addresses)  # an in-memory network refuses nothing

    def close(self) -> None:
        if not self._closed:
            self._hub._release(self._address)
        super().close()


def wait_readable(transports: Sequence[Transport], timeout_s: float) -> None:
    """Block until one of ``transports`` may have a datagram, or ``timeout_s`` has passed."""
    socks = [t.fileno() for t in transports if isinstance(t, UdpTransport)]
    if len(socks) == len(transports):
        select.select(socks, [], [], max(0.0, timeout_s))
    elif transports:
        transports[0].wait(timeout_s)
