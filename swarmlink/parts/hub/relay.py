"""The swarm network: relays each agent's MAVLink to the others only over links that are up now.

A link i → j is up when the RF medium delivered i's latest radio packet to j (the RADIO_RSSI frame
the medium sends on CAN says ``delivered``, and it is younger than ``link_timeout_s``), the two are
closer than ``range_m``, and a seeded draw passes ``packet_loss``. Every relayed or dropped
datagram is counted per link. Sans-I/O: datagrams and CAN frames in, (destination, bytes) out;
:mod:`~swarmlink.parts.hub.loop` puts it on a transport and a bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can
import numpy as np

from swarmlink.adapters.can import decode as can_decode
from swarmlink.adapters.contracts import HubCounters
from swarmlink.adapters.mavlink.codec import DatagramParser, Signing, signing_for
from swarmlink.adapters.mavlink.messages import GlobalPosition
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws.geo import LocalFrame
from swarmlink.scenario import Scenario


@dataclass(frozen=True)
class HubConfig:
    n_units: int
    frame: LocalFrame
    range_m: float = math.inf
    packet_loss: float = 0.0
    link_timeout_s: float = 3.0  # an RSSI verdict older than this no longer holds the link up
    use_radio: bool = True  # False: ideal RF (range and loss only)
    seed: int = 0
    signing: Signing | None = None  # relay only datagrams signed with this key

    def __post_init__(self) -> None:
        if self.n_units < 1:
            raise ParameterError(f"hub n_units={self.n_units!r}: expected ≥ 1")
        if not self.range_m > 0:
            raise ParameterError(f"hub range_m={self.range_m!r}: expected > 0")
        if not 0 <= self.packet_loss < 1:
            raise ParameterError(f"hub packet_loss={self.packet_loss!r}: expected in [0, 1)")

    @classmethod
    def from_scenario(cls, scn: Scenario) -> HubConfig:
        return cls(scn.n_units, scn.origin, scn.radio.range_m, scn.radio.packet_loss, seed=scn.seed,
                   signing=signing_for(scn.mavlink.signing_key))


class SwarmHub:
    def __init__(self, cfg: HubConfig):
        self.cfg = cfg
        n = cfg.n_units
        self.parsers = [DatagramParser(cfg.signing) for _ in range(n)]
        self.lat_lon = np.full((n, 2), np.nan)  # where each unit last said it is, degrees
        self._up_cache: tuple[float, np.ndarray] | None = None
        self.rf_up = np.zeros((n, n), bool)  # the medium's latest verdict, transmitter × receiver
        self.rf_at_s = np.full((n, n), -np.inf)
        self.delivered = np.zeros((n, n), np.int64)  # datagrams relayed, source × destination
        self.dropped = np.zeros((n, n), np.int64)
        self.bad_frames = 0
        self.rng = np.random.default_rng(cfg.seed)

    def on_can(self, msg: can.Message, now_s: float) -> None:
        """RADIO_RSSI reports of data packets set the RF state of a link; other frames are ignored."""
        try:
            f = can_decode(msg)
        except ProtocolError:
            self.bad_frames += 1
            return
        if f.name != "RADIO_RSSI" or f["kind"] != "data":
            return
        i, j = int(f["transmitter"]) - 1, int(f["receiver"]) - 1
        if 0 <= i < self.cfg.n_units and 0 <= j < self.cfg.n_units and i != j:
            self.rf_up[i, j] = f["delivered"] == "delivered"
            self.rf_at_s[i, j] = now_s
            self._up_cache = None

    def link_up(self, now_s: float) -> np.ndarray:
        """(N, N) bool: can i's datagram reach j now (before the loss draw)? Cached per instant."""
        if self._up_cache is not None and self._up_cache[0] == now_s:
            return self._up_cache[1]
        cfg = self.cfg
        up = np.ones((cfg.n_units, cfg.n_units), bool)
        if cfg.use_radio:
            up &= self.rf_up & (now_s - self.rf_at_s <= cfg.link_timeout_s)
        if math.isfinite(cfg.range_m):
            z = self.positions()
            d = np.abs(z[:, None] - z[None, :])
            up &= np.nan_to_num(d, nan=np.inf) < cfg.range_m
        np.fill_diagonal(up, False)
        self._up_cache = (now_s, up)
        return up

    def positions(self) -> np.ndarray:
        """Each unit's last reported position in the local frame (NaN until heard)."""
        z = np.full(self.cfg.n_units, np.nan + 0j)
        ok = ~np.isnan(self.lat_lon[:, 0])
        if ok.any():
            z[ok] = self.cfg.frame.to_complex(self.lat_lon[ok, 0], self.lat_lon[ok, 1])
        return z

    def on_datagram(self, src: int, data: bytes, now_s: float) -> list[int]:
        """A datagram from unit ``src``'s agent; returns the peers it reaches, in unit order."""
        if not 0 <= src < self.cfg.n_units:
            raise ParameterError(f"hub: source unit {src!r} is not in 0..{self.cfg.n_units - 1}")
        msgs = self.parsers[src].feed(data)
        if not msgs:
            return []
        for msg in msgs:
            if msg.get_type() == "GLOBAL_POSITION_INT":
                pos = GlobalPosition.from_mavlink(msg)
                if pos.in_range:
                    self.lat_lon[src] = (pos.lat_deg, pos.lon_deg)
                    self._up_cache = None
        ok = self.link_up(now_s)[src].copy()  # its diagonal is False: never back to src
        if self.cfg.packet_loss > 0:  # one draw per link up, in destination order
            up = np.flatnonzero(ok)
            ok[up] = self.rng.random(up.size) >= self.cfg.packet_loss
        miss = ~ok
        miss[src] = False
        self.delivered[src] += ok
        self.dropped[src] += miss
        return np.flatnonzero(ok).tolist()

    def counters(self, unknown_datagrams: int = 0, foreign_datagrams: int = 0) -> HubCounters:
        return HubCounters(self.delivered.copy(), self.dropped.copy(), unknown_datagrams,
                           self.bad_frames, foreign_datagrams,
                           sum(p.bad_signatures for p in self.parsers))
