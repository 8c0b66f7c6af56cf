"""MAVLink 2 adapters that are not vehicle-specific: a never-raising codec, typed messages, transports.

``codec`` turns datagrams from one peer into pymavlink messages (counting what it rejects) and packs
messages with a sequence number; ``messages`` gives them SI units in the field names; ``transport``
moves datagrams over UDP (sitl mode) or an in-memory hub (fast mode) behind one small interface.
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
