"""A ground-station port for a swarm: every vehicle's stream out to the stations, each station's
messages in to the vehicle they address, by MAVLink's routing rules (as mavlink-router routes
them). Sans-I/O: a datagram and where it came from in, (datagram, destination) pairs out.

* A datagram from a vehicle goes to every station, as it is: each vehicle speaks under its own
  system id, so a station sees N vehicles.
* A station's messages are split and routed one by one: one with a ``target_system`` (other than
  0, the broadcast) goes to that vehicle only; one without, or to 0, to every vehicle. A message
  for a system id that is no vehicle's is dropped and counted.
* A station is any address given at the start (``--gcs udp:HOST:PORT``: we send first, as
  ``sim_vehicle.py --out`` does) or any other that sends to the router's port.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field

from swarmlink.adapters.mavlink.codec import DatagramParser

Address = Hashable


@dataclass
class GcsRouter:
    """Routes between ``vehicles`` (address -> system id) and the stations."""

    vehicles: dict[Address, int]
    stations: list[Address] = field(default_factory=list)
    dropped: int = 0  # station messages for a system id that is no vehicle's
    rejected: int = 0  # station bytes that did not parse as MAVLink

    def __post_init__(self) -> None:
        self._by_sysid = {sysid: addr for addr, sysid in self.vehicles.items()}
        self._parsers: dict[Address, DatagramParser] = {}

    def route(self, data: bytes, source: Address) -> list[tuple[bytes, Address]]:
        if source in self.vehicles:
            return [(data, station) for station in self.stations]
        if source not in self.stations:
            self.stations.append(source)
        parser = self._parsers.setdefault(source, DatagramParser())
        before = parser.rejected
        out: list[tuple[bytes, Address]] = []
        for msg in parser.feed(data):
            packet = bytes(msg.get_msgbuf())
            target = getattr(msg, "target_system", 0)
            out.extend((packet, addr) for addr in self._destinations(target))
        self.rejected += parser.rejected - before
        return out

    def _destinations(self, target_system: int) -> Iterable[Address]:
        if target_system == 0:
            return self.vehicles
        addr = self._by_sysid.get(target_system)
        if addr is None:
            self.dropped += 1
            return ()
        return (addr,)
