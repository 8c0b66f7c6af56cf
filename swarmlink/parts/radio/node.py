"""The emulated MicaZ radio firmware: CAN frames and ``now_s`` in, CAN frames out (sans-I/O).

A node is a client of one server (§5.2: it runs a dBm law and quantises it to PA_LEVEL), the server
(fixed power; it ACKs every data packet with the RSSI it measured, R_im, and its own PT_m), or a
mesh peer (§5.1: broadcasts, ACKs every peer, runs the all-to-all law in mW).

One exchange of §5.2, all as frames of the shipped DBC:

    client  RADIO_TX(seq, pa_level, tx_dbm, dest=server)    "my packet is on air"
    medium  RADIO_RSSI(receiver=server, kind=data, seq)      what the server's CC2420 reads
    server  RADIO_ACK(dest=client, seq, rssi_dbm=R_im, tx_dbm=PT_m)
    medium  RADIO_RSSI(receiver=client, kind=ack, seq)       R_mi, what the client reads of the ACK
    client  law step k → k+1 once the law's inputs for seq are in; next RADIO_TX at the next tick

Frames that do not decode are counted in ``bad_frame_count`` and dropped; nothing raises out of
:meth:`RadioNode.on_frame`.
"""

from __future__ import annotations

import collections
import logging
import math
from dataclasses import dataclass, replace
from enum import StrEnum

import can
import numpy as np

from swarmlink.adapters.can import (
    BROADCAST,
    MAX_RADIO_NODE_ID,
    Frame,
    addressee,
    clamp,
    decode,
    encode,
    wrap,
)
from swarmlink.errors import ParameterError, ProtocolError
from swarmlink.laws import cc2420
from swarmlink.laws.power import LAWS, AllToAll, Observation, PowerLaw, make_law

log = logging.getLogger(__name__)

class Role(StrEnum):
    """What a radio is in its network (the DBC's RADIO_CONFIG role signal spells them the same)."""

    CLIENT = "client"  # of one server (§5.2)
    SERVER = "server"
    PEER = "peer"  # of a mesh (§5.1)


DEFAULT_LAW = {Role.CLIENT: "centralised_linear", Role.SERVER: "fixed", Role.PEER: "all_to_all"}
MESH_KAPPA = 0.5  # all-to-all gain a = −κ/Â_i from the first feedback round (our choice, see below)
HISTORY_LEN = 10_000  # law steps kept for plots and tests


@dataclass(frozen=True)
class NodeConfig:
    """One radio's configuration; every field checked here, once."""

    node_id: int
    role: Role = Role.CLIENT
    law: str = DEFAULT_LAW[Role.CLIENT]
    r_t_dbm: float = -70.0  # thesis Table 5.3 experiments: R_t = −70 dBm
    server_id: int = 0  # the server a client talks to (0: none yet)
    pa_level: int = cc2420.PA_LEVEL_MAX  # start (or fixed) power: P_max (Remark 5.1.4)
    period_s: float = 0.05  # one data packet per period
    status_period_s: float = 1.0  # RADIO_STATUS / RADIO_ERRORS cadence
    supply_v: float = cc2420.SUPPLY_V

    def __post_init__(self) -> None:
        if not (isinstance(self.node_id, int) and 1 <= self.node_id <= MAX_RADIO_NODE_ID):
            raise ParameterError(f"node_id={self.node_id!r}: expected 1..{MAX_RADIO_NODE_ID}")
        if self.role not in tuple(Role):
            raise ParameterError(
                f"node {self.node_id} role={self.role!r}: expected one of {', '.join(Role)}"
            )
        object.__setattr__(self, "role", Role(self.role))
        if self.law not in LAWS:
            raise ParameterError(f"node {self.node_id} law={self.law!r}: expected one of {sorted(LAWS)}")
        if self.role == Role.CLIENT and not 1 <= self.server_id <= MAX_RADIO_NODE_ID:
            raise ParameterError(f"node {self.node_id}: a client needs server_id 1..{MAX_RADIO_NODE_ID}")
        if self.role == Role.CLIENT and self.server_id == self.node_id:
            raise ParameterError(f"node {self.node_id}: a client cannot be its own server")
        if self.role == Role.SERVER and self.law != "fixed":
            raise ParameterError(f"node {self.node_id}: a server runs law fixed")
        if self.role == Role.PEER and self.law not in ("all_to_all", "fixed"):
            raise ParameterError(f"node {self.node_id}: a peer runs all_to_all or fixed")
        if self.role == Role.CLIENT and self.law == "all_to_all":
            raise ParameterError(f"node {self.node_id}: all_to_all is a peer law")
        if not (0 <= self.pa_level <= cc2420.PA_LEVEL_MAX):
            raise ParameterError(f"node {self.node_id} pa_level={self.pa_level}: expected 0..31")
        for name in ("period_s", "status_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"node {self.node_id} {name}={v!r}: expected > 0")
        if not math.isfinite(self.r_t_dbm):
            raise ParameterError(f"node {self.node_id} r_t_dbm={self.r_t_dbm!r}: expected finite")


@dataclass(frozen=True)
class Step:
    """One exchange k of a client, for plots: when it sent, at what power, what came back."""

    t_s: float
    tx_dbm: float  # PT_i(k), the PA_LEVEL output packet k went out with
    rssi_at_server_dbm: float  # R_im(k) from the ACK (NaN when lost)
    rssi_from_server_dbm: float  # R_mi(k) of the ACK (NaN when lost)


class RadioNode:
    """The firmware of one MicaZ; drive it with :meth:`on_frame` and :meth:`tick`."""

    def __init__(self, config: NodeConfig) -> None:
        self.config = config
        self.meter = cc2420.EnergyMeter(supply_v=config.supply_v)
        self.tx_count = 0
        self.rx_count = 0
        self.drop_count = 0
        self.bad_frame_count = 0
        self.seq = 0
        self.history: collections.deque[Step] = collections.deque(maxlen=HISTORY_LEN)
        self._t0: float | None = None
        self._last_s: float | None = None
        self._next_tx_s = 0.0
        self._next_status_s = 0.0
        self._airtime_s = 0.0
        self._reconfigure(config)

    def __repr__(self) -> str:
        c = self.config
        return f"RadioNode({c.node_id}, {c.role}, {c.law}, pa_level={self.pa_level})"

    @property
    def node_id(self) -> int:
        """This radio's CAN node ID; it acts only on frames addressed to it or to every node."""
        return self.config.node_id

    # --- configuration ------------------------------------------------------------------------
    def _reconfigure(self, config: NodeConfig) -> None:
        self.config = config
        self.pa_level = max(config.pa_level, cc2420.PA_LEVEL_MIN)
        self.tx_dbm = cc2420.pa_level_to_dbm(self.pa_level)
        self.tx_cmd = self.tx_dbm  # the law's continuous state; tx_dbm is what the PA does
        self.law: PowerLaw | None = None
        if config.law != "all_to_all":  # the mesh law's gain needs a first feedback round
            self.law = make_law(
                config.law, r_t=config.r_t_dbm, p_min=cc2420.TX_DBM_MIN, p_max=cc2420.TX_DBM_MAX
            )
        self._pending: dict[str, float] = {}
        self._peer_mw: dict[int, float] = {}
        self._stepped = True
        self._sent: tuple[float, float] | None = None  # (t_s, tx_dbm) of the packet in flight

    # --- inputs -------------------------------------------------------------------------------
    def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]:
        """Feed one frame from the bus; returns the frames to send. Never raises on bad input."""
        try:
            frame = decode(msg)
        except ProtocolError as err:
            self.bad_frame_count += 1
            log.debug("node %d: bad frame: %s", self.config.node_id, err)
            return []
        try:
            return self._handle(frame, now_s)
        except ParameterError as err:  # e.g. a RADIO_CONFIG asking for an impossible setup
            self.bad_frame_count += 1
            log.warning("node %d: unusable %s: %s", self.config.node_id, frame.name, err)
            return []

    def tick(self, now_s: float) -> list[can.Message]:
        """Advance the clock: send the next packet and status when due."""
        out: list[can.Message] = []
        self._account(now_s)
        if now_s >= self._next_tx_s:
            self._next_tx_s = max(self._next_tx_s + self.config.period_s, now_s)
            if self.config.role != Role.SERVER:
                out.append(self._transmit(now_s))
        if now_s >= self._next_status_s:
            self._next_status_s = max(self._next_status_s + self.config.status_period_s, now_s)
            out.extend(self.status(now_s))
        return out

    def status(self, now_s: float) -> list[can.Message]:
        """RADIO_STATUS and RADIO_ERRORS for this node, now."""
        nid = self.config.node_id
        uptime = 0.0 if self._t0 is None else now_s - self._t0
        return [
            encode(
                "RADIO_STATUS", nid, now_s,
                energy_mJ=clamp("RADIO_STATUS", "energy_mJ", round(self.meter.energy_mJ, 2)),
                tx_count=wrap("RADIO_STATUS", "tx_count", self.tx_count),
                rx_count=wrap("RADIO_STATUS", "rx_count", self.rx_count),
            ),
            encode(
                "RADIO_ERRORS", nid, now_s,
                drop_count=wrap("RADIO_ERRORS", "drop_count", self.drop_count),
                bad_frame_count=wrap("RADIO_ERRORS", "bad_frame_count", self.bad_frame_count),
                uptime_s=int(clamp("RADIO_ERRORS", "uptime_s", uptime)),
            ),
        ]

    # --- internals ----------------------------------------------------------------------------
    def _account(self, now_s: float) -> None:
        if self._t0 is None:
            self._t0 = self._last_s = now_s
            self._next_tx_s = self._next_status_s = now_s
        assert self._last_s is not None
        dt = max(0.0, now_s - self._last_s)
        self.meter.receive(max(0.0, dt - self._airtime_s))
        self._airtime_s = 0.0
        self._last_s = now_s

    def _send_air(self) -> None:
        self.meter.transmit(self.pa_level, cc2420.PACKET_AIRTIME_S)
        self._airtime_s += cc2420.PACKET_AIRTIME_S
        self.tx_count += 1

    def _transmit(self, now_s: float) -> can.Message:
        cfg = self.config
        if cfg.role == Role.PEER:
            self._mesh_step()
        elif self._sent is not None:  # close the last packet's exchange
            if not self._stepped:
                self.drop_count += 1  # its exchange did not complete before this packet
            self.history.append(
                Step(*self._sent, self._pending.get("rssi_at_server_dbm", math.nan),
                     self._pending.get("rssi_from_server_dbm", math.nan))
            )
        self._sent = (now_s, self.tx_dbm)
        self.seq = (self.seq + 1) % 256
        self._pending = {}
        self._peer_mw = {}
        self._stepped = False
        self._send_air()
        dest = cfg.server_id if cfg.role == Role.CLIENT else BROADCAST
        return encode(
            "RADIO_TX", cfg.node_id, now_s, seq=self.seq, pa_level=self.pa_level, law=cfg.law,
            dest=dest, tx_dbm=round(self.tx_dbm, 2),
        )

    def _handle(self, f: Frame, now_s: float) -> list[can.Message]:
        if addressee(f) not in (BROADCAST, self.config.node_id):
            return []  # for another radio
        if f.name == "RADIO_CONFIG":
            self._apply_config(f)
        elif f.name == "RADIO_RSSI":
            return self._on_rssi(f, now_s)
        elif f.name == "RADIO_ACK":
            self._on_ack(f, now_s)
        return []

    def _apply_config(self, f: Frame) -> None:
        new = replace(
            self.config, law=str(f["law"]), role=Role(str(f["role"])), server_id=int(f["server"]),
            pa_level=int(f["pa_level"]), r_t_dbm=float(f["r_t_dbm"]),
            period_s=float(f["period_ms"]) / 1000.0,
        )
        self._reconfigure(new)

    def _register_dbm(self, rssi_dbm: float) -> float:
        """What this node's firmware reads: the CC2420 RSSI register, back in dBm."""
        return float(cc2420.rssi_dbm_from_register(cc2420.rssi_register(rssi_dbm)))

    def _on_rssi(self, f: Frame, now_s: float) -> list[can.Message]:
        cfg = self.config
        if f["delivered"] != "delivered":
            self.drop_count += 1
            return []
        self.rx_count += 1
        rssi = self._register_dbm(float(f["rssi_dbm"]))
        if f["kind"] == "data" and cfg.role in (Role.SERVER, Role.PEER):
            self._send_air()
            return [
                encode(
                    "RADIO_ACK", cfg.node_id, now_s, dest=int(f["transmitter"]), seq=int(f["seq"]),
                    rssi_dbm=rssi, tx_dbm=round(self.tx_dbm, 2), lqi=int(f["lqi"]),
                )
            ]
        if (
            f["kind"] == "ack" and cfg.role == Role.CLIENT and f["transmitter"] == cfg.server_id
            and f["seq"] == self.seq
        ):
            self._pending["rssi_from_server_dbm"] = rssi
            self._client_step(now_s)
        return []

    def _on_ack(self, f: Frame, now_s: float) -> None:
        cfg = self.config
        if f["seq"] != self.seq:
            return  # a late ACK of an earlier packet
        if cfg.role == Role.CLIENT and f.node_id == cfg.server_id:
            self._pending["rssi_at_server_dbm"] = float(f["rssi_dbm"])
            self._pending["server_tx_dbm"] = float(f["tx_dbm"])
            self._client_step(now_s)
        elif cfg.role == Role.PEER:
            self._peer_mw[f.node_id] = 10.0 ** (float(f["rssi_dbm"]) / 10.0)

    def _client_step(self, now_s: float) -> None:
        assert self.law is not None
        if self._stepped or not all(n in self._pending for n in self.law.needs):
            return
        obs = Observation(**{n: self._pending[n] for n in self.law.needs})
        self.tx_cmd = float(self.law.step(np.array([self.tx_cmd]), obs)[0])
        self._set_power(self.tx_cmd)
        self._stepped = True

    def _mesh_step(self) -> None:
        """All-to-all (5.1.9) in mW: e_i is the mean of what the peers reported hearing of us.

        The thesis' gain a must satisfy −2/A_i < a < 0; on a radio A_i (~1e-7) is unknown
        beforehand, so the node sets a = −κ/Â_i once, from its first round (Â_i = e_i/P_i).
        """
        if not self._peer_mw or self.config.law == "fixed":
            return
        e = sum(self._peer_mw.values()) / len(self._peer_mw)
        p_mw = 10.0 ** (self.tx_cmd / 10.0)
        if self.law is None:
            a = -MESH_KAPPA * p_mw / e
            self.law = AllToAll(
                r_t=10.0 ** (self.config.r_t_dbm / 10.0),
                p_min=10.0 ** (cc2420.TX_DBM_MIN / 10.0), p_max=10.0 ** (cc2420.TX_DBM_MAX / 10.0),
                a=a,
            )
        p_next = float(self.law.step(np.array([p_mw]), Observation(mean_rss_at_peers=e))[0])
        self.tx_cmd = 10.0 * math.log10(p_next)
        self._set_power(self.tx_cmd)

    def _set_power(self, tx_dbm: float) -> None:
        self.pa_level = int(cc2420.quantise_dbm(tx_dbm))
        self.tx_dbm = cc2420.pa_level_to_dbm(self.pa_level)

