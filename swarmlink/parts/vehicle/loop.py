"""A vehicle's I/O loop: one :class:`~swarmlink.parts.vehicle.node.SitlNode` behind a transport.

``swarmlink-sitl`` serves it over UDP on a wall or lock-step clock; fast mode polls the same loop
over an in-memory link on its step clock.
"""

from __future__ import annotations

from swarmlink.adapters.mavlink.transport import Transport
from swarmlink.parts.vehicle.node import SitlNode

MAX_DRAIN = 256  # datagrams handled per poll, so a flood cannot stall the simulation


class VehicleLoop:
    """Datagrams in, the simulation run up to the clock, the vehicle's packets out."""

    def __init__(self, node: SitlNode, transport: Transport):
        self.node = node
        self.transport = transport

    def poll(self) -> float:
        """Setpoints and commands first (they act at the present sim time), then fly to the clock."""
        for data, peer in self.transport.drain(MAX_DRAIN):
            self.node.receive(data, peer)
        self.node.advance()
        self.flush()
        return self.node.clock.real_s_until(self.node.next_tick_s())

    def flush(self) -> None:
        packets = self.node.data_to_send()
        if not packets:
            return
        addrs = self.node.destinations()
        for pkt in packets:  # each packet to every address in turn: one copy on an in-memory link
            for addr in addrs:
                self.transport.send(pkt, addr)

    def wait(self, timeout_s: float) -> None:
        self.transport.wait(timeout_s)

    def close(self) -> None:
        self.transport.close()
