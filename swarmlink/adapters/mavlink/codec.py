"""MAVLink 2 packing and never-raising datagram parsing on pymavlink's generated ``common`` dialect.

A UDP datagram carries whole MAVLink packets. :class:`DatagramParser` feeds one datagram to the
peer's own pymavlink parser (``robust_parsing``: junk becomes ``BAD_DATA`` instead of an exception),
counts every rejected piece -- junk bytes, a bad CRC, a message id outside the dialect (its CRC
cannot be checked), a packet cut short at the end of the datagram -- and drops the partial tail so
the next datagram starts clean.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from swarmlink.errors import ParameterError

MAVLINK_V2_MAGIC = 0xFD  # MAVLink 2 start-of-frame byte (mavlink.io "Packet Serialization")
MAVLINK_V1_MAGIC = 0xFE


def source_system(data: bytes) -> int | None:
    """The sender's system id from a datagram's first packet header (v2: byte 5, v1: byte 3),
    without parsing it; None when the datagram does not start with a MAVLink packet."""
    if len(data) >= 6 and data[0] == MAVLINK_V2_MAGIC:
        return data[5]
    if len(data) >= 4 and data[0] == MAVLINK_V1_MAGIC:
        return data[3]
    return None


class Encoder:
    """Packs messages as MAVLink 2 from one (system, component), keeping the sequence number."""

    def __init__(self, system_id: int, component_id: int):
        if not 1 <= system_id <= 255:
            raise ParameterError(f"system_id must be in 1..255, got {system_id!r}")
        if not 0 <= component_id <= 255:
            raise ParameterError(f"component_id must be in 0..255, got {component_id!r}")
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.packets = 0

    @property
    def system_id(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def component_id(self) -> int:
        return int(self.mav.srcComponent)

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        """One MAVLink 2 packet, the sequence number advanced (what ``MAVLink.send`` does)."""
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.packets += 1
        return buf


class DatagramParser:
    """Decodes datagrams from one peer; bad input is counted in ``rejected``, never raised."""

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.accepted = 0
        self.rejected = 0
        self.last_error = ""

    def feed(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """Messages decoded from one whole datagram (possibly none)."""
        good: list[mavlink.MAVLink_message] = []
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception as err:  # pymavlink raises more than MAVError on some garbage
            self._reject(f"parser error: {err!r}")
            self._reset()
            return good
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self._reject(str(getattr(msg, "reason", "bad data")))
            elif isinstance(msg, mavlink.MAVLink_unknown):  # id outside our dialect: no CRC check
                self._reject(f"unknown message id {msg.get_msgId()}")
            else:
                self.accepted += 1
                good.append(msg)
        if self._mav.buf_len() > 0:
            self._reject(f"truncated packet: {self._mav.buf_len()} bytes left at datagram end")
            self._reset()
        return good

    def _reject(self, why: str) -> None:
        self.rejected += 1
        self.last_error = why

    def _reset(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
