"""The emulated MicaZ radio firmware: CAN frames and ``now_s`` in, CAN frames out (sans-I/O).

A node is a client of one server (§5.2: it runs a dBm law and quantises it to PA_LEVEL), the server
(fixed power; it ACKs every data packet with the RSSI it measured, R_im, and its own PT_m), or a
mesh peer (§5.1: broadcasts a beacon that carries part of its neighbour table, runs the all-to-all
law in mW on what its peers' tables say of it).

One exchange of §5.2, all as frames of the shipped DBC:

    client  RADIO_TX(seq, pa_level, tx_dbm, dest=server)    "my packet is on air"
    medium  RADIO_RSSI(receiver=server, kind=data, seq)      what the server's CC2420 reads
    server  RADIO_ACK(dest=client, seq, rssi_dbm=R_im, tx_dbm=PT_m)
    medium  RADIO_RSSI(receiver=client, kind=ack, seq)       R_mi, what the client reads of the ACK
    client  law step k → k+1 once the law's inputs for seq are in; next RADIO_TX at the next tick

A mesh peer's beacon, and what it tells the others (docs/theory.md §22):

    peer j  RADIO_TX(seq, dest=0, psdu_bytes)                 the beacon, with up to LINK_ENTRIES_MAX
    peer j  RADIO_LINK(seq, peer=i, peer_seq, rssi_dbm) × k   entries of j's table, part of it
    medium  RADIO_RSSI(receiver=i, transmitter=j, seq)        i heard beacon seq, or not
    peer i  takes j's entry for i (j heard i's beacon peer_seq at rssi_dbm) only if it heard seq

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
from swarmlink.laws import cc2420, mac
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
DATA_PSDU_BYTES = cc2420.PACKET_BYTES - mac.PHY_HEADER_BYTES  # MAC 11 B + payload 21 B + FCS 2 B
LINK_ENTRY_BYTES = 4  # a neighbour-table entry in a beacon: address 2 B, its seq 1 B, RSSI 1 B
LINK_ENTRIES_MAX = 4  # entries per beacon; a larger table rotates (airtime: docs/theory.md §22)
LINK_HOLD_S = 30.0  # a peer's report of us (or our reading of it) older than this is forgotten
LINK_STALE_BEACONS = 3  # a report of a beacon this many of ours old: the peer no longer hears us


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
    phase_s: float = 0.0  # the first packet this long after start (motes do not boot in step)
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
        if not (math.isfinite(self.phase_s) and self.phase_s >= 0):
            raise ParameterError(f"node {self.node_id} phase_s={self.phase_s!r}: expected ≥ 0")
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

    #: the frames it acts on; any other (a peer's RADIO_TX, STATUS, a position) it drops unread
    receives = frozenset({"RADIO_CONFIG", "RADIO_RSSI", "RADIO_ACK", "RADIO_LINK"})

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
        self._stepped = True
        # mesh: our readings of the peers' beacons, to tell them (peer -> its seq, RSSI, LQI, when);
        # what they told us, as the gain of our beacons at them (peer -> dB, when, how many of
        # our beacons old the one it heard was when the report came, our seq then); their
        # entries for us waiting for the medium's word on the beacon that carried them
        self._heard: dict[int, tuple[int, float, int, float]] = {}
        self._gain_db: dict[int, tuple[float, float, int, int]] = {}
        self._link_pending: dict[int, tuple[int, int, float]] = {}
        self._sent_dbm = np.full(256, np.nan)  # the power each of our seqs went out at
        self._cursor = 0  # where the next beacon's table entries start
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
                out.extend(self._transmit(now_s))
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
            self._next_tx_s = now_s + self.config.phase_s
            self._next_status_s = now_s
        assert self._last_s is not None
        dt = max(0.0, now_s - self._last_s)
        self.meter.receive(max(0.0, dt - self._airtime_s))
        self._airtime_s = 0.0
        self._last_s = now_s

    def _send_air(self, psdu_bytes: int = DATA_PSDU_BYTES) -> None:
        airtime = mac.airtime_s(psdu_bytes)
        self.meter.transmit(self.pa_level, airtime)
        self._airtime_s += airtime
        self.tx_count += 1

    def _transmit(self, now_s: float) -> list[can.Message]:
        cfg = self.config
        entries: list[tuple[int, tuple[int, float, int, float]]] = []
        if cfg.role == Role.PEER:
            self._mesh_step(now_s)
            entries = self._table_entries(now_s)
        elif self._sent is not None:  # close the last packet's exchange
            if not self._stepped:
                self.drop_count += 1  # its exchange did not complete before this packet
            self.history.append(
                Step(*self._sent, self._pending.get("rssi_at_server_dbm", math.nan),
                     self._pending.get("rssi_from_server_dbm", math.nan))
            )
        self._sent = (now_s, self.tx_dbm)
        self.seq = (self.seq + 1) % 256
        self._sent_dbm[self.seq] = self.tx_dbm
        self._pending = {}
        self._stepped = False
        psdu = DATA_PSDU_BYTES + LINK_ENTRY_BYTES * len(entries)
        self._send_air(psdu)
        dest = cfg.server_id if cfg.role == Role.CLIENT else BROADCAST
        out = [encode(
            "RADIO_TX", cfg.node_id, now_s, seq=self.seq, pa_level=self.pa_level, law=cfg.law,
            dest=dest, tx_dbm=round(self.tx_dbm, 2), psdu_bytes=psdu,
        )]  # fmt: skip
        out += [
            encode("RADIO_LINK", cfg.node_id, now_s, seq=self.seq, peer=peer, peer_seq=seq,
                   lqi=lqi, rssi_dbm=rssi)
            for peer, (seq, rssi, lqi, _) in entries
        ]
        return out

    def _table_entries(self, now_s: float) -> list[tuple[int, tuple[int, float, int, float]]]:
        """The next LINK_ENTRIES_MAX entries of our neighbour table, round robin over peers
        heard within LINK_HOLD_S: every peer hears its entry every ⌈peers/LINK_ENTRIES_MAX⌉ beacons."""
        for peer in [p for p, (_, _, _, t) in self._heard.items() if now_s - t > LINK_HOLD_S]:
            del self._heard[peer]
        peers = sorted(self._heard)
        if len(peers) <= LINK_ENTRIES_MAX:
            return [(p, self._heard[p]) for p in peers]
        start = self._cursor % len(peers)
        self._cursor = start + LINK_ENTRIES_MAX
        chosen = (peers[start:] + peers[:start])[:LINK_ENTRIES_MAX]
        return [(p, self._heard[p]) for p in chosen]

    def _handle(self, f: Frame, now_s: float) -> list[can.Message]:
        if addressee(f) not in (BROADCAST, self.config.node_id):
            return []  # for another radio
        if f.name == "RADIO_CONFIG":
            self._apply_config(f)
        elif f.name == "RADIO_RSSI":
            return self._on_rssi(f, now_s)
        elif f.name == "RADIO_ACK":
            self._on_ack(f, now_s)
        elif f.name == "RADIO_LINK" and self.config.role == Role.PEER:
            # an entry of f.node_id's table about us; it is ours only if its beacon reaches us
            self._link_pending[f.node_id] = (int(f["seq"]), int(f["peer_seq"]), float(f["rssi_dbm"]))
        return []

    def _apply_config(self, f: Frame) -> None:
        new = replace(
            self.config, law=str(f["law"]), role=Role(str(f["role"])), server_id=int(f["server"]),
            pa_level=int(f["pa_level"]), r_t_dbm=float(f["r_t_dbm"]),
            period_s=float(f["period_ms"]) / 1000.0,
        )
        self._reconfigure(new)

    def _on_rssi(self, f: Frame, now_s: float) -> list[can.Message]:
        cfg = self.config
        j, seq = int(f["transmitter"]), int(f["seq"])
        entry = self._link_pending.pop(j, None) if f["kind"] == "data" else None
        if f["delivered"] != "delivered":
            self.drop_count += 1
            return []
        self.rx_count += 1
        rssi = cc2420.register_dbm(float(f["rssi_dbm"]))  # what the firmware reads
        if f["kind"] == "data" and cfg.role == Role.PEER:
            self._heard[j] = (seq, rssi, int(f["lqi"]), now_s)
            if entry is not None and entry[0] == seq and math.isfinite(self._sent_dbm[entry[1]]):
                lag = (self.seq - entry[1]) % 256
                self._gain_db[j] = (entry[2] - float(self._sent_dbm[entry[1]]), now_s, lag, self.seq)
            return []
        if f["kind"] == "data" and cfg.role == Role.SERVER:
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

    def _client_step(self, now_s: float) -> None:
        assert self.law is not None
        if self._stepped or not all(n in self._pending for n in self.law.needs):
            return
        obs = Observation(**{n: self._pending[n] for n in self.law.needs})
        self.tx_cmd = float(self.law.step(np.array([self.tx_cmd]), obs)[0])
        self._set_power(self.tx_cmd)
        self._stepped = True

    def _mesh_step(self, now_s: float) -> None:
        """All-to-all (5.1.9) in mW: e_i is the mean of what the peers reported hearing of us.

        Each report is of one of our earlier beacons; taken as that beacon's gain G_ij and
        applied to our power now, so a report a few beacons old still says what the peer would
        hear now (the tables rotate: with many peers, a peer's word on us is seconds old). A
        peer whose latest word is of a beacon LINK_STALE_BEACONS or more of ours old, or who has
        said nothing for LINK_STALE_BEACONS of its table's rounds, has stopped hearing us: it
        counts at the sensitivity, an upper bound of what it receives, so a radio that moved out
        of its peers' range raises its power instead of holding it.
        The thesis' gain a must satisfy −2/A_i < a < 0; on a radio A_i (~1e-7) is unknown
        beforehand, so the node sets a = −κ/Â_i once, from its first round (Â_i = e_i/P_i).
        """
        for peer in [p for p, (_, t, _, _) in self._gain_db.items() if now_s - t > LINK_HOLD_S]:
            del self._gain_db[peer]
        if not self._gain_db or self.config.law == "fixed":
            return
        rounds = -(-max(1, len(self._heard)) // LINK_ENTRIES_MAX)  # beacons between its words on us
        rss_dbm = [
            g + self.tx_dbm
            if lag < LINK_STALE_BEACONS and (self.seq - seq) % 256 <= LINK_STALE_BEACONS * rounds
            else cc2420.SENSITIVITY_DBM
            for g, _, lag, seq in self._gain_db.values()
        ]
        e = sum(10.0 ** (r / 10.0) for r in rss_dbm) / len(rss_dbm)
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

