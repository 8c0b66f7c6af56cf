"""The radio layer's CAN frames: one DBC shipped in the package, read by cantools, its layouts
compiled once (:class:`_Codec`) for encoding and decoding.

Every frame is a 29-bit extended ID laid out like DroneCAN: priority (bits 28–26), message type
(bits 25–8), 0 (bit 7), source node ID (bits 6–0), so two nodes never send different data under one
ID. The DBC lists each message with node ID 0 and is loaded with :data:`FRAME_ID_MASK`.
:func:`encode` and :func:`decode` are pure (sans-I/O); buses come from :mod:`swarmlink.adapters.can.bus`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType

import can
import cantools
from cantools.database.can import Database
from cantools.database.can import Message as DbcMessage

from swarmlink.errors import ParameterError, ProtocolError

DBC_NAME = "swarmlink.dbc"  # package data of swarmlink.adapters.can
FRAME_ID_MASK = 0x1FFFFF80  # keep priority and type, drop the source node ID (bits 6–0)
NODE_ID_MASK = 0x7F  # bits 6–0: source node ID
MAX_RADIO_NODE_ID = 125  # radios use 1..125
TOOL_NODE_ID = 126  # an orchestrator or a tool sending RADIO_CONFIG
MEDIUM_NODE_ID = 127  # the RF medium, source of every RADIO_RSSI
BROADCAST = 0  # dest / target 0 means every node
#: The signal naming the one node a frame is for (BROADCAST: every node); other frames are for all
ADDRESSEE = {"RADIO_TX": "dest", "RADIO_ACK": "dest", "RADIO_RSSI": "receiver", "RADIO_CONFIG": "target",
             "RADIO_LINK": "peer"}


def dbc_path() -> str:
    """Filesystem path of the shipped DBC (for ``python -m cantools decode``)."""
    return str(resources.files(__name__).joinpath(DBC_NAME))


@functools.cache
def database() -> Database:
    """The shipped DBC, strict, with the node-ID bits masked out of frame lookups."""
    text = resources.files(__name__).joinpath(DBC_NAME).read_text(encoding="utf-8")
    db = cantools.database.load_string(text, "dbc", strict=True, frame_id_mask=FRAME_ID_MASK)
    assert isinstance(db, Database)
    return db


def _message(name: str) -> DbcMessage:
    try:
        return database().get_message_by_name(name)
    except KeyError:
        names = sorted(m.name for m in database().messages)
        raise ParameterError(f"frame {name!r}: not in {DBC_NAME}; expected one of {names}") from None


def choices(frame: str, signal: str) -> dict[str, int]:
    """Name → raw value of an enumerated signal, read from the DBC's VAL_ table."""
    sig = _message(frame).get_signal_by_name(signal)
    return {str(v): int(k) for k, v in (sig.choices or {}).items()}


@functools.cache
def signal_range(frame: str, signal: str) -> tuple[float, float]:
    """[minimum, maximum] of a DBC signal: the physical values :func:`encode` accepts."""
    sig = _message(frame).get_signal_by_name(signal)
    assert sig.minimum is not None and sig.maximum is not None, f"{frame}.{signal} has no range"
    return float(sig.minimum), float(sig.maximum)


def clamp(frame: str, signal: str, value: float) -> float:
    """``value`` saturated to the signal's DBC range (a reading beyond what the frame carries)."""
    lo, hi = signal_range(frame, signal)
    return min(max(float(value), lo), hi)


def wrap(frame: str, signal: str, count: int) -> int:
    """A counter modulo the signal's range (0..maximum), as a hardware counter rolls over."""
    return int(count) % (int(signal_range(frame, signal)[1]) + 1)


@dataclass(frozen=True)
class Frame:
    """A decoded frame: its DBC name, the source node ID and its physical signal values."""

    name: str
    node_id: int
    signals: Mapping[str, float | int | str]  # read-only: decoded frames are shared (cached)

    def __getitem__(self, key: str) -> float | int | str:
        return self.signals[key]


def addressee(f: Frame) -> int:
    """The node a decoded frame is for, or BROADCAST (the DBC's dest/receiver/target signal)."""
    signal = ADDRESSEE.get(f.name)
    return BROADCAST if signal is None else int(f[signal])


def frame_id(name: str, node_id: int) -> int:
    """The 29-bit ID of message ``name`` sent by ``node_id``."""
    if not (isinstance(node_id, int) and 1 <= node_id <= NODE_ID_MASK):
        raise ParameterError(f"node_id={node_id!r}: expected an integer 1..{NODE_ID_MASK}")
    return _message(name).frame_id | node_id


class _Codec:
    """One DBC message's layout compiled once: each signal's bit field and cantools' own
    conversion object, so a frame packs and unpacks in a loop over its signals instead of through
    cantools' general machinery (a seventh of fast mode's time went there). The same checks as
    ``Message.encode(strict=True)``: every signal given, known choices, values within the DBC
    range (to cantools' tolerance of a millionth of a step); tested byte for byte against it.
    Unpacking gives the physical values ``raw × scale + offset`` as cantools' conversions compute
    them, a choice by its name, and refuses what the DBC does not allow."""

    def __init__(self, msg: DbcMessage):
        self.name, self.length = msg.name, msg.length
        self.names = frozenset(s.name for s in msg.signals)
        self.signals = []  # packing: bit field, conversion, range with tolerance, choice values
        self.fields = []  # unpacking: bit field, scale, offset, choice names, DBC range
        for sig in msg.signals:
            assert sig.byte_order == "little_endian", f"{msg.name}.{sig.name}: big-endian"
            assert not sig.is_float, f"{msg.name}.{sig.name}: a float signal"
            conv = sig.conversion
            tol = abs(conv.scale) * 1e-6
            self.signals.append((
                sig.name, sig.start, sig.length, conv,
                None if sig.minimum is None else sig.minimum - tol,
                None if sig.maximum is None else sig.maximum + tol,
                {str(v): int(k) for k, v in conv.choices.items()} if conv.choices else None,
            ))  # fmt: skip
            self.fields.append((
                sig.name, sig.start, sig.length, sig.is_signed, conv.scale, conv.offset,
                {int(k): str(v) for k, v in conv.choices.items()} if conv.choices else None,
                sig.minimum, sig.maximum,
            ))  # fmt: skip

    def encode(self, values: Mapping[str, float | str]) -> bytes:
        if values.keys() != self.names:
            missing, extra = sorted(self.names - values.keys()), sorted(values.keys() - self.names)
            raise ValueError(f"signals missing {missing}, unknown {extra}")
        x = 0
        for name, start, length, conv, lo, hi, inverse in self.signals:
            v = values[name]
            if isinstance(v, str):
                if inverse is None or v not in inverse:
                    raise ValueError(f'invalid value for signal "{name}": "{v}"')
                raw = inverse[v]
            else:
                raw = conv.numeric_scaled_to_raw(v)
                if not (conv.choices and raw in conv.choices) and (
                    (lo is not None and v < lo) or (hi is not None and v > hi)
                ):
                    raise ValueError(f'signal "{name}" = {v} outside the DBC range')
            x |= (int(raw) & ((1 << length) - 1)) << start
        return x.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, float | int | str]:
        """Physical values, a choice by its name; ValueError naming the signal for a raw value
        that is no choice, or a value outside the DBC range."""
        x = int.from_bytes(data, "little")
        out: dict[str, float | int | str] = {}
        for name, start, length, signed, scale, offset, labels, lo, hi in self.fields:
            raw = (x >> start) & ((1 << length) - 1)
            if signed and raw >> (length - 1):
                raw -= 1 << length
            v = raw * scale + offset
            if labels is not None:
                if raw not in labels:
                    raise ValueError(f"{name}={v} is no known choice")
                out[name] = labels[raw]
            elif not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ValueError(f"{name}={v} outside [{lo}, {hi}]")
            else:
                out[name] = v
        return out


@functools.cache
def _codec(name: str) -> _Codec:
    return _Codec(_message(name))


def encode(name: str, node_id: int, timestamp: float = 0.0, **signals: float | str) -> can.Message:
    """A python-can Message of DBC frame ``name`` from ``node_id``; values checked as cantools'
    strict encode checks them."""
    codec = _codec(name)
    try:
        data = codec.encode(signals)
    except (TypeError, ValueError) as err:
        raise ParameterError(f"encode {name} from node {node_id}: {err}") from err
    return can.Message(
        timestamp=timestamp,
        arbitration_id=frame_id(name, node_id),
        is_extended_id=True,
        data=data,
    )


def decode(msg: can.Message) -> Frame:
    """Decode one received frame; anything unusable raises ProtocolError naming what and where.

    Pure, so results are cached: N endpoints in one process decoding one frame cost one decode.
    """
    return _decode(msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                   msg.is_error_frame, msg.dlc, bytes(msg.data))


@functools.lru_cache(maxsize=4096)
def _decode(
    arbitration_id: int, extended: bool, remote: bool, error: bool, dlc: int, data: bytes
) -> Frame:
    where = f"CAN id 0x{arbitration_id:08X}"
    if error or remote:
        raise ProtocolError(f"{where}: error or remote frame, not a radio frame")
    if not extended:
        raise ProtocolError(f"{where}: 11-bit ID; radio frames use 29-bit extended IDs")
    try:
        dbc = database().get_message_by_frame_id(arbitration_id)
    except KeyError:
        raise ProtocolError(f"{where}: unknown message type (not in {DBC_NAME})") from None
    node_id = arbitration_id & NODE_ID_MASK
    if node_id == 0:
        raise ProtocolError(f"{where} ({dbc.name}): source node ID 0 is reserved")
    if dlc != dbc.length or len(data) != dbc.length:
        raise ProtocolError(f"{where} ({dbc.name}) from node {node_id}: DLC {dlc}, expected {dbc.length}")
    try:
        values = _codec(dbc.name).decode(data)
    except ValueError as err:
        raise ProtocolError(f"{where} ({dbc.name}) from node {node_id}: {err}") from None
    return Frame(dbc.name, node_id, MappingProxyType(values))
