"""What a run keeps: the vehicles' MAVLink (tlog), the CAN log, every controller tick, and what the
outcome needs from the streams (last positions, touchdowns).

Both modes listen to the vehicles the same way: each vehicle streams to the recorder's transport
(``--out`` in sitl mode, an in-memory address in fast mode), and a :class:`StreamRecorder` maps
each datagram's sender to its unit.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from swarmlink.adapters.can.record import CanLog
from swarmlink.adapters.contracts import TickRecord
from swarmlink.adapters.mavlink.codec import DatagramParser, signing_for
from swarmlink.adapters.mavlink.messages import GlobalPosition, parse_touchdown
from swarmlink.adapters.mavlink.transport import Address, Transport
from swarmlink.parts.clock import Clock
from swarmlink.scenario import Scenario

MAX_DRAIN = 4096  # datagrams recorded per poll: every vehicle's streams of one step, and more


@dataclass
class UnitWatch:
    """A vehicle as seen on its MAVLink stream: last position, touchdown, landed."""

    parser: DatagramParser = field(default_factory=DatagramParser)
    position: GlobalPosition | None = None
    touchdown: tuple[float, float] | None = None  # lat_deg, lon_deg
    touchdown_t_s: float = math.nan
    # (vehicle time_boot_ms, recorder stamp) of the first and the latest position: real-time factor
    first_boot: tuple[int, float] | None = None
    last_boot: tuple[int, float] | None = None

    @property
    def real_time_factor(self) -> float:
        first, last = self.first_boot, self.last_boot
        if first is None or last is None or last[1] <= first[1]:
            return math.nan
        return (last[0] - first[0]) / 1000.0 / (last[1] - first[1])


class Recorder:
    """tlog (MAVProxy's format: 8-byte big-endian µs timestamp + packet), the CAN log
    (``can_log=False`` when another process writes it), per-tick tracks, and the unit watches."""

    def __init__(self, out_dir: Path, scn: Scenario, *, can_log: bool = True):
        self.out_dir = out_dir
        out_dir.mkdir(parents=True, exist_ok=True)
        self.n = scn.n_units
        self.epoch_s = scn.start_utc.timestamp()  # tlog stamps of sim time (fast mode)
        signing = signing_for(scn.mavlink.signing_key)
        self.watch = [UnitWatch(DatagramParser(signing)) for _ in range(self.n)]
        self.tlog = open(out_dir / "flight.tlog", "wb") if scn.outputs.tlog else None
        log_path = out_dir / "can.blf" if scn.outputs.can_log and can_log else None
        self.can_log = CanLog(log_path, self.n)
        self.tracks: list[tuple[int, TickRecord]] = []

    def _tlog(self, packet: bytes, stamp_s: float) -> None:
        if self.tlog is not None:
            self.tlog.write(struct.pack(">Q", int(stamp_s * 1e6)))
            self.tlog.write(packet)

    def vehicle(self, unit: int, data: bytes, t_s: float, stamp_s: float | None = None) -> None:
        """A datagram from unit ``unit``'s vehicle at sim time ``t_s`` (``stamp_s``: the tlog's
        timestamp in Unix seconds, by default the scenario's ``start_utc`` + sim time)."""
        w = self.watch[unit]
        stamp = self.epoch_s + t_s if stamp_s is None else stamp_s
        for msg in w.parser.feed(data):
            self._tlog(bytes(msg.get_msgbuf()), stamp)
            kind = msg.get_type()
            if kind == "GLOBAL_POSITION_INT":
                w.position = GlobalPosition.from_mavlink(msg)
                w.last_boot = (w.position.time_boot_ms, stamp)
                w.first_boot = w.first_boot or w.last_boot
            elif kind == "STATUSTEXT" and w.touchdown is None:
                w.touchdown = parse_touchdown(msg.text)
                if w.touchdown is not None:
                    w.touchdown_t_s = t_s

    def setpoint(self, data: bytes, t_s: float) -> None:
        """A datagram an agent sent its vehicle (fast mode: sitl agents send theirs directly)."""
        self._tlog(data, self.epoch_s + t_s)

    def track(self, unit: int) -> Callable[[TickRecord], None]:
        """Where unit ``unit``'s agent puts its tick records in this process."""
        return lambda record: self.tracks.append((unit, record))

    def landed_count(self) -> int:
        return sum(w.touchdown is not None for w in self.watch)

    def done(self, dead: set[int]) -> bool:
        """Every unit has touched down or its vehicle is dead: the run can stop."""
        return all(w.touchdown is not None or k in dead for k, w in enumerate(self.watch))

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
        self.can_log.close()


class StreamRecorder:
    """The vehicles' streams arriving on one transport, each sender mapped to its unit."""

    def __init__(
        self,
        recorder: Recorder,
        transport: Transport,
        unit_of: dict[Address, int],
        clock: Clock,
        stamp: Callable[[], float] | None = None,
    ):
        self.recorder, self.transport, self.unit_of = recorder, transport, unit_of
        self.clock, self.stamp = clock, stamp

    def poll(self) -> None:
        for data, addr in self.transport.drain(MAX_DRAIN):
            unit = self.unit_of.get(addr)
            if unit is not None:
                stamp = None if self.stamp is None else self.stamp()
                self.recorder.vehicle(unit, data, self.clock.now_s(), stamp)

    def close(self) -> None:
        self.transport.close()
