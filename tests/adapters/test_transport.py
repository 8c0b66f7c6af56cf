"""One contract for every datagram transport: real UDP on 127.0.0.1 and the in-memory hub."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarmlink.adapters.mavlink.transport import MemoryHub, Transport, UdpTransport, parse_udp_url
from swarmlink.errors import ParameterError


@pytest.fixture(params=["udp", "memory"])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[Transport, Transport]]:
    if request.param == "udp":
        a, b = UdpTransport(), UdpTransport()
    else:
        hub = MemoryHub()
        a, b = hub.transport("a"), hub.transport("b")
    yield a, b
    a.close()
    b.close()


def test_datagrams_arrive_whole_in_order_with_the_sender(pair) -> None:
    a, b = pair
    for i in range(5):
        assert a.send(bytes([i]) * (i + 1), b.local_address)
    got = [b.recv(timeout_s=5.0) for _ in range(5)]
    assert [d for d, _ in got] == [bytes([i]) * (i + 1) for i in range(5)]
    assert all(src == a.local_address for _, src in got)


def test_recv_returns_none_when_nothing_came(pair) -> None:
    a, _ = pair
    assert a.recv(0.0) is None
    assert a.recv(0.01) is None


@pytest.mark.parametrize("bad", [-1.0, float("nan")])
def test_recv_rejects_bad_timeouts(pair, bad: float) -> None:
    with pytest.raises(ParameterError):
        pair[0].recv(bad)


def test_closed_transport_refuses_use(pair) -> None:
    a, b = pair
    a.close()
    with pytest.raises(ParameterError):
        a.send(b"x", b.local_address)
    with pytest.raises(ParameterError):
        a.recv(0.0)


def test_udp_binds_loopback_by_default_with_an_os_chosen_port() -> None:
    with UdpTransport() as t:
        host, port = t.local_address
        assert host == "127.0.0.1" and port > 0


def test_udp_asks_the_kernel_for_the_receive_buffer_it_is_given() -> None:
    """SO_RCVBUF as asked, within the kernel's cap (Linux: net.core.rmem_max; it reports twice
    what it grants, its own bookkeeping included); a buffer of no bytes is refused."""
    asked = 1 << 21
    cap = int(Path("/proc/sys/net/core/rmem_max").read_text())
    with UdpTransport(receive_buffer_bytes=asked) as t:
        assert t._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) >= min(asked, cap)
    with pytest.raises(ParameterError, match="receive_buffer_bytes"):
        UdpTransport(receive_buffer_bytes=0)


def test_memory_datagram_to_a_gone_peer_vanishes_as_on_udp() -> None:
    hub = MemoryHub()
    a = hub.transport("a")
    hub.transport("b").close()
    assert a.send(b"x", "b") is True  # UDP's sendto to a closed port succeeds too
    assert hub.undeliverable == 1 and a.send_errors == 0
    with pytest.raises(ParameterError):
        hub.transport("a")  # one transport per address


def test_memory_tap_sees_every_datagram_with_its_ends() -> None:
    seen = []
    hub = MemoryHub(tap=lambda data, src, dst: seen.append((data, src, dst)))
    a, b = hub.transport("a"), hub.transport("b")
    a.send(b"1", "b")
    b.send(b"2", "nobody")
    assert seen == [(b"1", "a", "b"), (b"2", "b", "nobody")]


def test_send_to_each_is_one_send_per_address_in_order(pair) -> None:
    a, b = pair
    assert a.send_to_each(b"x", [b.local_address, b.local_address]) == 2
    assert a.send(b"y", b.local_address)
    end = time.monotonic() + 5.0
    got: list = []
    while len(got) < 3 and time.monotonic() < end:
        b.wait(0.1)
        got += b.drain(10)
    assert got == [(b"x", a.local_address)] * 2 + [(b"y", a.local_address)]
    a.close()
    with pytest.raises(ParameterError):
        a.send_to_each(b"x", [b.local_address])


def test_memory_send_to_each_taps_each_copy_and_counts_a_gone_peer() -> None:
    seen = []
    hub = MemoryHub(tap=lambda data, src, dst: seen.append((bytes(data), src, dst)))
    a, b, c = hub.transport("a"), hub.transport("b"), hub.transport("c")
    c.close()
    a.send_to_each(b"1", ["c", "b"])
    assert seen == [(b"1", "a", "c"), (b"1", "a", "b")]
    assert hub.undeliverable == 1 and [d for d, _ in b.drain(10)] == [b"1"]


def test_drain_takes_what_is_waiting_up_to_its_limit(pair) -> None:
    a, b = pair
    for i in range(5):
        a.send(bytes([i]), b.local_address)
    b.wait(5.0)
    end = time.monotonic() + 5.0
    got: list = []
    while len(got) < 3 and time.monotonic() < end:  # UDP: the five may arrive a moment apart
        got += b.drain(3 - len(got))
    assert [d for d, _ in got] == [b"\x00", b"\x01", b"\x02"]
    rest: list = []
    while len(rest) < 2 and time.monotonic() < end:
        rest += b.drain(10)
    assert [d for d, _ in rest] == [b"\x03", b"\x04"] and b.drain(10) == []


def test_wait_returns_at_the_timeout_when_nothing_comes(pair) -> None:
    _, b = pair
    t0 = time.monotonic()
    b.wait(0.05)
    assert time.monotonic() - t0 >= 0.04 and b.recv(0.0) is None


@pytest.mark.parametrize(
    "url, expected",
    [("udp:127.0.0.1:14550", ("127.0.0.1", 14550)), ("udp:localhost:1", ("localhost", 1))],
)
def test_parse_udp_url(url: str, expected: tuple[str, int]) -> None:
    assert parse_udp_url(url) == expected


@pytest.mark.parametrize(
    "url", ["tcp:127.0.0.1:5760", "udp:127.0.0.1", "udp::14550", "udp:h:port", "udp:h:70000"]
)
def test_parse_udp_url_names_what_is_wrong(url: str) -> None:
    with pytest.raises(ParameterError, match="udp"):
        parse_udp_url(url)
