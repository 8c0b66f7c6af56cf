"""The RF medium as a bus participant (source node 127): packets in, RSSI reports out (sans-I/O).

It keeps each radio's latest transmit power (every radio transmits continuously, as the thesis'
CDMA model has it), turns each RADIO_TX and RADIO_ACK into RADIO_RSSI reports at the receivers
from one :meth:`Medium.evaluate`, and takes positions from its ``motion`` function of time or from
RADIO_POSITION frames.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import can
import numpy as np

from swarmlink.adapters.can import BROADCAST, MEDIUM_NODE_ID, Frame, clamp, decode, encode
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws import cc2420
from swarmlink.laws.channel import Evaluation, Medium

log = logging.getLogger(__name__)


Motion = Callable[[float], np.ndarray]  # now_s -> positions (N, 2|3) in metres


class Air:
    """The channel between radios ``node_ids`` (row i of positions is node_ids[i])."""

    def __init__(
        self,
        node_ids: list[int],
        positions_m: np.ndarray,
        medium: Medium,
        motion: Motion | None = None,
    ) -> None:
        if len(set(node_ids)) != len(node_ids) or medium.n != len(node_ids):
            raise ParameterError(f"air: {len(node_ids)} distinct node ids for {medium.n} radios")
        self.node_ids = list(node_ids)
        self.index = {nid: i for i, nid in enumerate(node_ids)}
        self.positions_m = np.array(positions_m, dtype=float)
        medium.gains_db(self.positions_m)  # validates the shape now, not at the first packet
        self.medium = medium
        self.motion = motion
        self.tx_dbm = np.full(len(node_ids), np.nan)  # NaN: not heard yet
        self.bad_frame_count = 0
        self._last_s: float | None = None
        # the channel at this instant, kept until time, a position or a power moves, so a packet's
        # N−1 ACKs cost one evaluation, not N−1. Not when the medium draws per evaluation: a peer's
        # ACK and its own packet read the same link, and would share one noise/delivery draw
        self._ev: Evaluation | None = None

    def __repr__(self) -> str:
        return f"Air(nodes={self.node_ids})"

    def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]:
        """Feed one bus frame; returns RADIO_RSSI reports. Never raises on bad input."""
        try:
            f = decode(msg)
        except ProtocolError as err:
            self.bad_frame_count += 1
            log.debug("medium: bad frame: %s", err)
            return []
        if f.name == "RADIO_POSITION":
            return self._on_position(f)
        if f.name not in ("RADIO_TX", "RADIO_ACK"):
            return []
        i = self.index.get(f.node_id)
        if i is None:
            self.bad_frame_count += 1
            log.debug("medium: %s from node %d, which is not on this channel", f.name, f.node_id)
            return []
        dest = int(f["dest"])
        if f.name == "RADIO_ACK" and dest == BROADCAST:
            self.bad_frame_count += 1
            return []
        receivers = [j for j in range(len(self.node_ids)) if j != i]
        if dest != BROADCAST:
            if dest not in self.index or self.index[dest] == i:
                self.bad_frame_count += 1
                return []
            receivers = [self.index[dest]]
        tx = float(f["tx_dbm"])
        if tx != self.tx_dbm[i]:  # NaN (not heard yet) never equals
            self.tx_dbm[i] = tx
            self._ev = None
        self._advance(now_s)
        if self._ev is None or self.medium.draws:
            self._ev = self.medium.evaluate(self.positions_m, self.tx_dbm)
        ev = self._ev
        kind = "data" if f.name == "RADIO_TX" else "ack"
        out = []
        for j in receivers:
            cir = clamp("RADIO_RSSI", "cir_db", ev.cir_db[i, j])
            out.append(
                encode(
                    "RADIO_RSSI", MEDIUM_NODE_ID, now_s,
                    receiver=self.node_ids[j], transmitter=f.node_id, seq=int(f["seq"]), kind=kind,
                    delivered="delivered" if ev.delivered[i, j] else "lost",
                    lqi=int(cc2420.lqi_from_sinr_db(cir)),
                    rssi_dbm=round(clamp("RADIO_RSSI", "rssi_dbm", ev.measured_dbm[i, j]), 2),
                    cir_db=round(cir, 2),
                )
            )
        return out

    def tick(self, now_s: float) -> list[can.Message]:
        """Advance the channel's time (fading, motion); the medium sends nothing on its own."""
        self._advance(now_s)
        return []

    def _advance(self, now_s: float) -> None:
        if self._last_s is not None and now_s > self._last_s:
            self.medium.advance(now_s - self._last_s)
        if self._last_s is None or now_s > self._last_s:
            self._last_s = now_s
            self._ev = None
            if self.motion is not None:
                self.positions_m = np.asarray(self.motion(now_s), dtype=float)

    def _on_position(self, f: Frame) -> list[can.Message]:
        i = self.index.get(f.node_id)
        if i is None:
            return []
        xyz = [float(f["x_m"]), float(f["y_m"]), float(f["z_m"])]
        self.positions_m[i] = xyz[: self.positions_m.shape[1]]
        self._ev = None
        return []
