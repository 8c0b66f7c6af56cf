"""The RF medium as a bus participant (source node 127): packets in, RSSI reports out (sans-I/O).

It turns each RADIO_TX and RADIO_ACK into RADIO_RSSI reports at the receivers, and takes
positions from its ``motion`` function of time or from RADIO_POSITION frames. Two MACs
(docs/theory.md §20):

* ``cdma``, the thesis' model: every radio transmits continuously at its latest power, and a
  packet is judged at once by one :meth:`Medium.evaluate` (chapter 5's reproductions);
* ``csma``: a packet goes on air for its airtime after IEEE 802.15.4 unslotted CSMA-CA
  (:class:`~swarmlink.laws.mac.Csma`), and is judged against the transmissions that overlapped it
  (:meth:`Medium.evaluate_packet`) once it has ended, at the next frame or tick after that.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can
import numpy as np

from swarmlink.adapters.can import BROADCAST, MEDIUM_NODE_ID, Frame, clamp, decode, encode
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws import cc2420
from swarmlink.laws.channel import Evaluation, Medium
from swarmlink.laws.mac import CCA_S, MACS, SHR_S, Csma, Transmission

log = logging.getLogger(__name__)


Motion = Callable[[float], np.ndarray]  # now_s -> positions (N, 2|3) in metres
ACK_PSDU_BYTES = cc2420.PACKET_BYTES - 6  # a RADIO_ACK is a data frame of our usual length


@dataclass(frozen=True)
class _Packet:
    """What the MAC carries for the medium: who sent which packet to whom, at what power."""

    sender: int
    node_id: int
    seq: int
    kind: str  # "data" | "ack"
    receivers: tuple[int, ...]
    tx_dbm: float


class Air:
    """The channel between radios ``node_ids`` (row i of positions is node_ids[i]).

    ``handoff_jitter_s`` (csma): a packet queued during a tick is handed to the MAC at a seeded
    uniform instant of the next ``handoff_jitter_s``, as the radios' own timers would, instead of
    every radio of a tick at one instant (the radio host ticks every 50 ms; a mote's timer does not).
    ``range_m`` (the scenario's ``radio.range_m``): a broadcast is reported only at the radios
    within that horizontal distance of its sender, as the hub relays only between them; with a
    finite range a packet costs reports at its neighbours, not at all N − 1 radios.
    """

    def __init__(
        self,
        node_ids: list[int],
        positions_m: np.ndarray,
        medium: Medium,
        motion: Motion | None = None,
        mac: str = "cdma",
        handoff_jitter_s: float = 0.0,
        range_m: float = math.inf,
    ) -> None:
        if len(set(node_ids)) != len(node_ids) or medium.n != len(node_ids):
            raise ParameterError(f"air: {len(node_ids)} distinct node ids for {medium.n} radios")
        if mac not in MACS:
            raise ParameterError(f"air mac={mac!r}: expected one of {', '.join(MACS)}")
        p = medium.params
        if mac == "csma" and p.cca_mode != 2 and not p.cca_dbm > p.noise_floor_dbm:
            raise ParameterError(
                f"air cca_dbm={p.cca_dbm:g}: expected above the noise floor "
                f"({p.noise_floor_dbm:g} dBm), or no CCA would ever find the channel clear"
            )
        if not handoff_jitter_s >= 0:
            raise ParameterError(f"air handoff_jitter_s={handoff_jitter_s!r}: expected ≥ 0")
        if not range_m > 0:
            raise ParameterError(f"air range_m={range_m!r}: expected > 0 m (inf for none)")
        self.range_m = range_m
        self.node_ids = list(node_ids)
        self.index = {nid: i for i, nid in enumerate(node_ids)}
        self.positions_m = np.array(positions_m, dtype=float)
        medium.gains_db(self.positions_m)  # validates the shape now, not at the first packet
        self.medium = medium
        self.motion = motion
        self.mac = mac
        self.handoff_jitter_s = handoff_jitter_s
        self.csma = Csma(medium.n, medium.rng) if mac == "csma" else None
        self.tx_dbm = np.full(len(node_ids), np.nan)  # NaN: not heard yet
        self.bad_frame_count = 0
        self.packets = 0  # packets put on air (csma: that got channel access)
        self._last_s: float | None = None
        self._t0_s: float | None = None
        self._judge: list[Transmission] = []  # csma: on air or ended, not judged yet
        self._recent: list[Transmission] = []  # csma: what may still overlap a packet to judge
        # cdma: the channel at this instant, kept until time, a position or a power moves, so a
        # packet's N−1 ACKs cost one evaluation, not N−1. Not when the medium draws per
        # evaluation: a peer's ACK and its own packet read the same link, and would share a draw
        self._ev: Evaluation | None = None

    def __repr__(self) -> str:
        return f"Air(nodes={self.node_ids}, mac={self.mac})"

    def channel_load(self, now_s: float) -> float:
        """Airtime per second since the first frame: the share of time the channel was busy
        (csma; cdma radios are on air all the time by assumption, so it reads NaN there)."""
        if self.csma is None or self._t0_s is None or now_s <= self._t0_s:
            return float("nan")
        return self.csma.airtime_total_s / (now_s - self._t0_s)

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
        packet = self._packet(f)
        if packet is None:
            return []
        if self._t0_s is None:
            self._t0_s = now_s
        i = packet.sender
        if packet.tx_dbm != self.tx_dbm[i]:  # NaN (not heard yet) never equals
            self.tx_dbm[i] = packet.tx_dbm
            self._ev = None
        if self.csma is None:
            return self._cdma(packet, now_s)
        out = self.tick(now_s)
        psdu = int(f["psdu_bytes"]) if f.name == "RADIO_TX" else ACK_PSDU_BYTES
        jitter = self.medium.rng.uniform(0.0, self.handoff_jitter_s) if self.handoff_jitter_s else 0.0
        self.csma.offer(i, now_s + jitter, psdu, packet)
        return out

    def _packet(self, f: Frame) -> _Packet | None:
        i = self.index.get(f.node_id)
        if i is None:
            self.bad_frame_count += 1
            log.debug("medium: %s from node %d, which is not on this channel", f.name, f.node_id)
            return None
        dest = int(f["dest"])
        if f.name == "RADIO_ACK" and dest == BROADCAST:
            self.bad_frame_count += 1
            return None
        if math.isfinite(self.range_m):
            d = np.hypot(*(self.positions_m[:, :2] - self.positions_m[i, :2]).T)
            receivers = tuple(int(j) for j in np.flatnonzero(d < self.range_m) if j != i)
        else:
            receivers = tuple(j for j in range(len(self.node_ids)) if j != i)
        if dest != BROADCAST:
            if dest not in self.index or self.index[dest] == i:
                self.bad_frame_count += 1
                return None
            receivers = (self.index[dest],)
        kind = "data" if f.name == "RADIO_TX" else "ack"
        return _Packet(i, f.node_id, int(f["seq"]), kind, receivers, float(f["tx_dbm"]))

    def _cdma(self, packet: _Packet, now_s: float) -> list[can.Message]:
        self._advance(now_s)
        if self._ev is None or self.medium.draws:
            self._ev = self.medium.evaluate(self.positions_m, self.tx_dbm)
        ev, i = self._ev, packet.sender
        self.packets += 1
        rx = list(packet.receivers)
        return self._reports(packet, ev.delivered[i, rx], ev.measured_dbm[i, rx], ev.cir_db[i, rx],
                             now_s)

    def _reports(self, packet: _Packet, delivered: Sequence[bool], rssi_dbm: Sequence[float],
                 cir_db: Sequence[float], now_s: float) -> list[can.Message]:
        """RADIO_RSSI of ``packet`` at each of its receivers (the sequences in their order); the
        LQIs in one call per packet, not one per receiver."""
        cir = [clamp("RADIO_RSSI", "cir_db", c) for c in cir_db]
        lqi = cc2420.lqi_from_sinr_db(cir).tolist()
        return [
            encode(
                "RADIO_RSSI", MEDIUM_NODE_ID, now_s,
                receiver=self.node_ids[j], transmitter=packet.node_id, seq=packet.seq,
                kind=packet.kind, delivered="delivered" if ok else "lost", lqi=q,
                rssi_dbm=round(clamp("RADIO_RSSI", "rssi_dbm", p), 2), cir_db=round(c, 2),
            )
            for j, ok, p, c, q in zip(packet.receivers, delivered, rssi_dbm, cir, lqi, strict=True)
        ]  # fmt: skip

    def tick(self, now_s: float) -> list[can.Message]:
        """Advance the channel's time (fading, motion); csma: the MAC up to ``now_s``, and the
        reports of every packet that ended before it."""
        self._advance(now_s)
        if self.csma is None:
            return []
        started, failed = self.csma.run_until(now_s, self._busy)
        self.packets += len(started)
        self._judge.extend(started)
        self._recent.extend(started)
        out = []
        for packet in failed:  # channel access failure: not on air, so nobody heard it
            assert isinstance(packet, _Packet)
            k = len(packet.receivers)
            out += self._reports(packet, [False] * k, [self.medium.params.noise_floor_dbm] * k,
                                 [-300.0] * k, now_s)
        done = [t for t in self._judge if t.end_s < now_s]
        if done:
            self._judge = [t for t in self._judge if t.end_s >= now_s]
            for t in done:
                out.extend(self._verdicts(t, now_s))
            oldest = min((t.start_s for t in self._judge), default=now_s)
            self._recent = [t for t in self._recent if t.end_s > oldest]
        return out

    def _busy(self, node: int, t_s: float, on_air: list[Transmission]) -> bool:
        if not on_air:
            return False
        synced = [t.start_s + SHR_S <= t_s + CCA_S for t in on_air]
        return self.medium.cca_busy(self.positions_m, node, [t.node for t in on_air],
                                    [t.key.tx_dbm for t in on_air], synced)  # type: ignore[attr-defined]

    def _verdicts(self, t: Transmission, now_s: float) -> list[can.Message]:
        packet = t.key
        assert isinstance(packet, _Packet)
        overlap = [q for q in self._recent if q is not t and q.overlaps(t)]
        ev = self.medium.evaluate_packet(
            self.positions_m, packet.sender, packet.tx_dbm, [q.node for q in overlap],
            [q.key.tx_dbm for q in overlap],  # type: ignore[attr-defined]
        )
        rx = list(packet.receivers)
        return self._reports(packet, ev.delivered[rx], ev.measured_dbm[rx], ev.cir_db[rx], now_s)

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
