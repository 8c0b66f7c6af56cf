"""MAVLink 2 packing and never-raising datagram parsing on pymavlink's generated ``common`` dialect.

A UDP datagram carries whole MAVLink packets. :class:`DatagramParser` feeds one datagram to the
peer's own pymavlink parser (``robust_parsing``: junk becomes ``BAD_DATA`` instead of an exception),
counts every rejected piece -- junk bytes, a bad CRC, a message id outside the dialect (its CRC
cannot be checked), a packet cut short at the end of the datagram -- and drops the partial tail so
the next datagram starts clean.

MAVLink 2 signing (mavlink.io "Message signing") is optional: an :class:`Encoder` given a
:class:`Signing` signs every packet, and a :class:`DatagramParser` given one rejects every packet
that is unsigned, signed with another key or replayed (counted in ``bad_signatures`` too).

The unsigned packets of messages made of plain numbers (every one a fast run sends) are packed
and decoded by a :class:`CompiledMessage` built once from pymavlink's own class: its struct, field
order and CRC extra, the frame as ``MAVLink_message._pack`` and ``MAVLink.decode`` make it, in a
third of their time (they were a tenth of a fast step). It gives pymavlink's bytes and messages
exactly (tested over the dialect); anything else, and any packet whose CRC fails, goes to
pymavlink, so a rejection reads as pymavlink says it.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time
from dataclasses import dataclass
from operator import attrgetter

from fastcrc.crc16 import mcrf4xx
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


SIGNING_ENV = "SWARMLINK_SIGNING_KEY"  # a passphrase; its SHA-256 is the key, as MAVProxy derives it
SIGNING_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z: the signing timestamp's origin


@dataclass(frozen=True)
class Signing:
    """A MAVLink 2 signing key (32 bytes) and the link id this end signs with."""

    key: bytes
    link_id: int = 0

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise ParameterError(f"signing key: expected 32 bytes, got {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ParameterError(f"signing link_id: expected 0..255, got {self.link_id}")

    @classmethod
    def from_passphrase(cls, passphrase: str, link_id: int = 0) -> Signing:
        """The key MAVProxy's ``signing setup PASSPHRASE`` makes: SHA-256 of the passphrase."""
        if not passphrase:
            raise ParameterError("signing passphrase: expected a non-empty string")
        return cls(hashlib.sha256(passphrase.encode("utf-8")).digest(), link_id)

    def __repr__(self) -> str:  # never print the key
        return f"Signing(key=<{len(self.key)} bytes>, link_id={self.link_id})"


def signing_for(scenario_key: str = "") -> Signing | None:
    """The passphrase in :data:`SIGNING_ENV`, else the scenario's, as a Signing; None if neither
    is set (signing off). The environment wins, so a key can stay out of scenario files."""
    text = os.environ.get(SIGNING_ENV) or scenario_key
    return Signing.from_passphrase(text) if text else None


def signing_timestamp(unix_s: float) -> int:
    """MAVLink's signing timestamp: 10 µs units since 2015-01-01 (never negative)."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


_V2_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id
_CRC = struct.Struct("<H")


class CompiledMessage:
    """One message type's MAVLink 2 frame without signing, compiled from its pymavlink class:
    what ``MAVLink_message._pack`` packs and ``MAVLink.decode`` returns, byte for byte and field
    for field. Only for messages of plain numbers (no arrays, no chars): :func:`compiled`."""

    def __init__(self, cls: type[mavlink.MAVLink_message]):
        self.cls = cls
        self.msg_id = int(cls.id)
        self.struct: struct.Struct = cls.unpacker
        names = cls.ordered_fieldnames
        get = attrgetter(*names)
        self.values = get if len(names) > 1 else (lambda m: (get(m),))
        self.crc_extra = bytes([cls.crc_extra])
        self.order = None if list(cls.orders) == list(range(len(names))) else list(cls.orders)

    def pack(self, msg: mavlink.MAVLink_message, seq: int, system_id: int,
             component_id: int) -> bytes:
        """The packet, its payload's trailing zeros cut as MAVLink 2 does (one byte stays)."""
        payload = self.struct.pack(*self.values(msg)).rstrip(b"\0") or b"\0"
        head = _V2_HEADER.pack(MAVLINK_V2_MAGIC, len(payload), 0, 0, seq, system_id,
                               component_id, self.msg_id & 0xFFFF, self.msg_id >> 16)
        body = head + payload
        return body + _CRC.pack(mcrf4xx(body[1:] + self.crc_extra, 0xFFFF))

    def decode(self, data: bytes) -> mavlink.MAVLink_message | None:
        """The message of one unsigned packet of this type (:func:`_one_v2_packet`), None if its
        CRC fails (pymavlink then says why)."""
        crc = data[-2] | data[-1] << 8
        if mcrf4xx(data[1:-2] + self.crc_extra, 0xFFFF) != crc:
            return None
        size = self.struct.size
        payload = data[mavlink.HEADER_LEN_V2:-2]
        if len(payload) < size:
            payload += bytes(size - len(payload))
        values = self.struct.unpack(payload[:size])
        if self.order is not None:
            values = tuple(values[k] for k in self.order)
        msg = self.cls(*values)
        buf = bytearray(data)
        msg._msgbuf, msg._payload, msg._crc = buf, buf[6:-2], crc  # as MAVLink.decode sets them
        msg._header = mavlink.MAVLink_header(self.msg_id, data[2], data[3], data[1], data[4],
                                             data[5], data[6])
        return msg


_COMPILED: dict[int, CompiledMessage | None] = {}


def compiled(msg_id: int) -> CompiledMessage | None:
    """The compiled frame of a dialect message made of plain numbers, None for the others."""
    try:
        return _COMPILED[msg_id]
    except KeyError:
        cls = mavlink.mavlink_map.get(msg_id)
        plain = cls is not None and all(n == 1 for n in cls.lengths) and not any(
            "char" in t for t in cls.fieldtypes)
        found = _COMPILED[msg_id] = CompiledMessage(cls) if plain else None
        return found


class Encoder:
    """Packs messages as MAVLink 2 from one (system, component), keeping the sequence number;
    signed with ``signing`` when given (its timestamp starts at ``unix_s``, default now)."""

    def __init__(self, system_id: int, component_id: int, signing: Signing | None = None,
                 unix_s: float | None = None):
        if not 1 <= system_id <= 255:
            raise ParameterError(f"system_id must be in 1..255, got {system_id!r}")
        if not 0 <= component_id <= 255:
            raise ParameterError(f"component_id must be in 0..255, got {component_id!r}")
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        if signing is not None:
            sg = self.mav.signing
            sg.secret_key, sg.link_id, sg.sign_outgoing = signing.key, signing.link_id, True
            sg.timestamp = signing_timestamp(time.time() if unix_s is None else unix_s)
        self.packets = 0
        self._signed = signing is not None

    @property
    def system_id(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def component_id(self) -> int:
        return int(self.mav.srcComponent)

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        """One MAVLink 2 packet, the sequence number advanced (what ``MAVLink.send`` does)."""
        mav = self.mav
        frame = None if self._signed else compiled(type(msg).id)  # an instance may have an id field
        if frame is None:
            buf = bytes(msg.pack(mav))
        else:
            buf = frame.pack(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        mav.seq = (mav.seq + 1) % 256
        self.packets += 1
        return buf


def _one_v2_packet(data: bytes) -> bool:
    """Whether ``data`` is exactly one MAVLink 2 packet by its header (length, signed flag and no
    other incompat flag): what nearly every datagram of ours is, and pymavlink's parser frames
    and decodes it byte loop aside as :meth:`MAVLink.decode` does."""
    signed = mavlink.MAVLINK_IFLAG_SIGNED
    frame = mavlink.HEADER_LEN_V2 + 2  # header and CRC around the payload
    return (len(data) >= frame and data[0] == MAVLINK_V2_MAGIC and not data[2] & ~signed
            and len(data) == frame + data[1]
            + (mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if data[2] & signed else 0))


class Datagram(bytes):
    """A datagram between two ends of ours in one process (fast mode's in-memory links): its
    bytes, and what the first parser without signing made of them, so the copies the hub relays
    to every peer are parsed once and not once per peer. A parser that checks signatures parses
    it afresh: whether a signed packet passes depends on what that parser has seen."""

    decoded: tuple[tuple[mavlink.MAVLink_message, ...], tuple[str, ...]] | None = None


class DatagramParser:
    """Decodes datagrams from one peer; bad input is counted in ``rejected``, never raised.
    With ``signing``, only packets signed with its key pass (the others: ``bad_signatures``)."""

    def __init__(self, signing: Signing | None = None) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._signed = signing is not None
        if signing is not None:  # no allow_unsigned_callback: unsigned packets are refused
            self._mav.signing.secret_key = signing.key
        self.accepted = 0
        self.rejected = 0
        self.bad_signatures = 0
        self.last_error = ""

    def feed(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """Messages decoded from one whole datagram (possibly none)."""
        shared = isinstance(data, Datagram) and not self._signed
        if shared and data.decoded is not None:
            good, rejections = data.decoded
        else:
            good, rejections = self._parse(data)
            if shared:
                data.decoded = (good, rejections)
        self.accepted += len(good)
        for why in rejections:
            self.bad_signatures += "signature" in why
            self.rejected += 1
            self.last_error = why
        return list(good)

    def _parse(
        self, data: bytes
    ) -> tuple[tuple[mavlink.MAVLink_message, ...], tuple[str, ...]]:
        """(messages, why each rejected piece was): every datagram starts on a clean parser, so
        the answer depends on the bytes alone (and, with signing, on the packets seen before)."""
        good: list[mavlink.MAVLink_message] = []
        rejections: list[str] = []
        try:
            if _one_v2_packet(data):  # what parse_buffer would do with it, less its byte loop
                frame = None  # a parser with a key refuses unsigned packets: pymavlink's
                if not self._signed and not data[2] & mavlink.MAVLINK_IFLAG_SIGNED:
                    frame = compiled(data[7] | data[8] << 8 | data[9] << 16)
                msg = None if frame is None else frame.decode(data)
                try:
                    msgs = [self._mav.decode(bytearray(data)) if msg is None else msg]
                except mavlink.MAVError as err:  # robust_parsing's BAD_DATA for the packet
                    msgs = [mavlink.MAVLink_bad_data(bytearray(data), err.message)]
            else:
                msgs = self._mav.parse_buffer(data) or []
        except Exception as err:  # pymavlink raises more than MAVError on some garbage
            self._reset()
            return (), (f"parser error: {err!r}",)
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                rejections.append(str(getattr(msg, "reason", "bad data")))
            elif isinstance(msg, mavlink.MAVLink_unknown):  # id outside our dialect: no CRC check
                rejections.append(f"unknown message id {msg.get_msgId()}")
            else:
                good.append(msg)
        if self._mav.buf_len() > 0:
            rejections.append(f"truncated packet: {self._mav.buf_len()} bytes left at datagram end")
            self._reset()
        return tuple(good), tuple(rejections)

    def _reset(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
