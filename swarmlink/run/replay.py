"""``swarmlink replay DIR --gcs udp:HOST:PORT``: a recorded run's vehicles, played to ground
stations at the pace they flew (× ``speed``), so QGroundControl or MAVProxy shows the swarm again.

Only the vehicles' own messages are played (their autopilot component): a station sees the
vehicles as it would have live, each under its own system id; what the agents sent them, which a
fast-mode tlog also holds, stays in the log. Either mode's tlog plays.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink import mavutil

from swarmlink.adapters.mavlink.codec import mavlink
from swarmlink.adapters.mavlink.transport import Address, UdpTransport
from swarmlink.errors import OutputError, ParameterError
from swarmlink.run.interrupts import raise_pending


@dataclass(frozen=True)
class Replayed:
    messages: int
    vehicles: int
    span_s: float  # the recording's own time, first message to last


def replay(run_dir: Path, stations: Sequence[Address], speed: float = 1.0,
           sleep: Callable[[float], None] = time.sleep) -> Replayed:
    """Send ``run_dir/flight.tlog``'s vehicle messages to every station; returns what was sent."""
    if not (speed > 0 and speed < float("inf")):
        raise ParameterError(f"--speed {speed!r}: expected a finite number > 0")
    if not stations:
        raise ParameterError("replay: no station to play to (--gcs udp:HOST:PORT)")
    tlog = Path(run_dir) / "flight.tlog"
    if not tlog.is_file():
        raise OutputError(f"{tlog}: no tlog to replay (is {run_dir} a run folder with "
                          "outputs.tlog on?)")
    log = mavutil.mavlink_connection(str(tlog), dialect="common", robust_parsing=True)
    sent, vehicles = 0, set()
    first_ts = last_ts = None
    start = time.monotonic()
    with UdpTransport() as out:
        while (msg := log.recv_msg()) is not None:
            raise_pending()
            if msg.get_type() == "BAD_DATA" or \
                    msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
                continue
            ts = float(msg._timestamp)
            if first_ts is None:
                first_ts = ts
            due = start + (ts - first_ts) / speed - time.monotonic()
            if due > 0:
                sleep(due)
            packet = bytes(msg.get_msgbuf())
            for station in stations:
                out.send(packet, station)
            sent += 1
            vehicles.add(msg.get_srcSystem())
            last_ts = ts
    span = 0.0 if first_ts is None or last_ts is None else last_ts - first_ts
    return Replayed(sent, len(vehicles), span)
