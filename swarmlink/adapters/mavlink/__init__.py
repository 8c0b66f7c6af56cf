"""MAVLink 2 adapters that are not vehicle-specific: a never-raising datagram codec and transports.

``codec`` turns datagrams from one peer into pymavlink messages (counting what it rejects) and packs
messages with a sequence number; ``transport`` moves datagrams over UDP or an in-memory hub behind
one small interface. Fast mode needs neither transport: it hands bytes to the sans-I/O endpoints.
"""

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, mavlink
from swarmlink.adapters.mavlink.transport import (
    Address,
    MemoryHub,
    MemoryTransport,
    Transport,
    UdpTransport,
    parse_udp_url,
)

__all__ = [
    "Address",
    "DatagramParser",
    "Encoder",
    "MemoryHub",
    "MemoryTransport",
    "Transport",
    "UdpTransport",
    "mavlink",
    "parse_udp_url",
]
