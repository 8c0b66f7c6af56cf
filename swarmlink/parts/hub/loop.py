"""The swarm hub's I/O loop: agents' datagrams in on one transport, relayed copies out, the RF
medium's verdicts read off the radio layer's bus.

A sender is known by the system id of its datagram's first packet and bound to the address it
first sent from (or the one given at spawn, ``bind``): datagrams with its system id from anywhere
else are dropped and counted (``foreign``), so no one on the machine can speak for a unit. A bus
that goes away stops no relaying: the links' verdicts age out, so the hub
then relays nothing, as a dead radio network would.
"""

from __future__ import annotations

import logging

import can

from swarmlink.adapters.can.bus import TRANSPORT_ERRORS, shutdown
from swarmlink.adapters.contracts import HubCounters
from swarmlink.adapters.mavlink.codec import source_system
from swarmlink.adapters.mavlink.transport import Address, Transport
from swarmlink.parts.clock import Clock
from swarmlink.parts.hub.relay import SwarmHub
from swarmlink.parts.ratelog import RateLimitedLog

log = logging.getLogger(__name__)

MAX_DRAIN = 1024  # datagrams relayed per poll (N agents send a few each per controller period)
POLL_S = 0.01  # real s between polls at most: the bus's frames cannot wake the loop
#: a batch of relays to one agent stays within one Ethernet frame's UDP payload (1472 bytes)
BATCH_BYTES = 1400
#: what the hub reads off the bus: the medium's verdicts
RECEIVES = ("RADIO_RSSI",)


class HubLoop:
    """``batch_s`` > 0: the copies for one agent are gathered for up to that long (sim s) and go
    as one datagram of whole MAVLink packets, as MAVLink over UDP allows (at most
    ``BATCH_BYTES``): with N agents each sends N − 1 datagrams' worth per period, and one process
    per agent woke, read and parsed each (sitl mode; 0, every copy at once, in fast mode)."""

    def __init__(
        self, hub: SwarmHub, transport: Transport, bus: can.BusABC | None, clock: Clock,
        bus_name: str = "bus", bind: dict[int, Address] | None = None, batch_s: float = 0.0,
    ):  # fmt: skip
        self.hub, self.transport, self.bus, self.clock = hub, transport, bus, clock
        self.batch_s = batch_s
        self._batches: dict[Address, tuple[list[bytes], int]] = {}  # packets and their bytes
        self._flush_at_s: float | None = None
        self.bus_name = bus_name  # for messages: "bus remote:127.0.0.1:PORT"
        self.addr_of: dict[int, Address] = dict(bind or {})  # unit -> its agent's address
        self.unknown = 0  # datagrams not from one of the run's agents: counted, dropped
        self.foreign = 0  # a unit's system id from another address than its agent's: dropped
        self.log = RateLimitedLog(log)

    def poll(self) -> float:
        now = self.clock.now_s()
        self._read_bus(now)
        n = self.hub.cfg.n_units
        for data, addr in self.transport.drain(MAX_DRAIN):
            sysid = source_system(data)
            if sysid is None or not 1 <= sysid <= n:
                self.unknown += 1
                continue
            bound = self.addr_of.setdefault(sysid - 1, addr)
            if bound != addr:
                self.foreign += 1
                self.log.warn("foreign", now, f"datagram as unit {sysid} from {addr!r} dropped: "
                              f"unit {sysid} is {bound!r} ({self.foreign} so far)")
                continue
            addr_of = self.addr_of
            to = [addr_of[dst] for dst in self.hub.on_datagram(sysid - 1, data, now)
                  if dst in addr_of]
            if self.batch_s <= 0:
                self.transport.send_to_each(data, to)
            else:
                for addr in to:
                    self._batch(data, addr, now)
        return self._flush(self.clock.now_s())

    def _batch(self, data: bytes, addr: Address, now_s: float) -> None:
        packets, size = self._batches.get(addr, ([], 0))
        if packets and size + len(data) > BATCH_BYTES:
            self.transport.send(b"".join(packets), addr)
            packets, size = [], 0
        packets.append(data)
        self._batches[addr] = (packets, size + len(data))
        if self._flush_at_s is None:
            self._flush_at_s = now_s + self.batch_s

    def _flush(self, now_s: float, force: bool = False) -> float:
        """Send the gathered batches once due; the real s until the next poll."""
        if self._flush_at_s is None:
            return POLL_S
        if not force and now_s < self._flush_at_s:
            return min(POLL_S, self.clock.real_s_until(self._flush_at_s))
        for addr, (packets, _) in self._batches.items():
            self.transport.send(b"".join(packets), addr)
        self._batches.clear()
        self._flush_at_s = None
        return POLL_S

    def _read_bus(self, now_s: float) -> None:
        if self.bus is None:
            return
        try:
            while (frame := self.bus.recv(timeout=0.0)) is not None:
                self.hub.on_can(frame, now_s)
        except TRANSPORT_ERRORS as err:
            log.error("%s lost (%s: %s): links age out, relaying goes on", self.bus_name,
                      type(err).__name__, err)
            shutdown(self.bus)
            self.bus = None

    def counters(self) -> HubCounters:
        return self.hub.counters(self.unknown, self.foreign)

    def wait(self, timeout_s: float) -> None:
        self.transport.wait(timeout_s)

    def close(self) -> None:
        self._flush(self.clock.now_s(), force=True)  # what was counted relayed goes out
        if self.bus is not None:
            shutdown(self.bus)
        self.transport.close()
