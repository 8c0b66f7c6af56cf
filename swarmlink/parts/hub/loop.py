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
#: what the hub reads off the bus: the medium's verdicts
RECEIVES = ("RADIO_RSSI",)


class HubLoop:
    def __init__(
        self, hub: SwarmHub, transport: Transport, bus: can.BusABC | None, clock: Clock,
        bus_name: str = "bus", bind: dict[int, Address] | None = None,
    ):  # fmt: skip
        self.hub, self.transport, self.bus, self.clock = hub, transport, bus, clock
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
            for dst, copy in self.hub.on_datagram(sysid - 1, data, now):
                if dst in self.addr_of:
                    self.transport.send(copy, self.addr_of[dst])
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
        if self.bus is not None:
            shutdown(self.bus)
        self.transport.close()
