"""The RF channel for N radios: positions and transmit powers in; RSS, CIR, delivery out.

Pure numpy, vectorised over links, no I/O and no clock (the caller advances time with
:meth:`Medium.advance`). The model is the thesis' (docs/theory.md §20):

* gain G_ij in dB = R_0 − 10η log10(d/d_0) + S_ij + F_ij(t) + g_tx,i + g_rx,j (5.2.1–5.2.2), with
  shadowing S static per link and reciprocal (S_ij = S_ji, §5.2.3), F a reciprocal AR(1) fading term;
* RSS R_ij = P_i G_ij + η (5.1.2), measured with N(0, σ_ν²) dB error (5.1.14);
* CDMA CIR γ_ij = P_i G_ij / (Σ_{k≠i,j} P_k G_kj + η) (5.1.1), every active node transmitting
  (:meth:`Medium.evaluate`), or the same ratio over the transmissions that overlap one packet in
  time (:meth:`Medium.evaluate_packet`, for the airtime model of :mod:`swarmlink.laws.mac`);
* delivered when RSS ≥ sensitivity and CIR ≥ γ_t, optionally thinned by the IEEE 802.15.4
  O-QPSK packet-reception curve of the SNR.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.special import comb

from swarmlink.errors import ParameterError
from swarmlink.laws import cc2420, mac
from swarmlink.laws.power import fading_step_db, reciprocal_shadowing_db

R0_DBM = -39.0  # RSS at d_0 from a 0 dBm MicaZ, dBm (thesis Table 5.2: E(R_0) ≈ −39 dBm)
D0_M = 0.1  # reference distance d_0 (thesis §5.2.3: d_0 = 10 cm)
NOISE_FLOOR_DBM = -100.0  # η: kTB over 2 MHz is −111 dBm, plus an assumed 11 dB noise figure


@dataclass(frozen=True)
class ChannelParams:
    """Everything the channel needs besides positions and powers; checked once here."""

    r0_dbm: float = R0_DBM
    d0_m: float = D0_M
    exponent: float = 2.0  # path attenuation factor η of (5.2.1); 2 = free space
    shadowing_db: float = 2.0  # σ of the static reciprocal shadowing S_ij (Fig 5.5 uses 2)
    fading_db: float = 0.0  # σ of the temporal fading F_ij(t); 0 = static channel
    coherence_s: float = 1.0  # AR(1) time constant of F, s
    measurement_db: float = 0.0  # σ_ν of the RSS measurement error, dB (Fig 5.5 uses 0.4)
    noise_floor_dbm: float = NOISE_FLOOR_DBM
    sensitivity_dbm: float = cc2420.SENSITIVITY_DBM
    gamma_t: float = 0.1  # CIR threshold of the receivers, linear (thesis §5.1.4)
    prr_curve: bool = False  # thin deliveries with the O-QPSK reception curve of the SNR
    packet_bytes: int = cc2420.PACKET_BYTES
    #: CCA energy threshold of the airtime model (mac "csma"), dBm: the CC2420's reset value;
    #: 802.15.4 allows up to 10 dB above the sensitivity (−85 dBm here)
    cca_dbm: float = mac.CCA_THRESHOLD_DBM
    #: CCA mode of the airtime model (the CC2420's MDMCTRL0.CCA_MODE, ``mac.CCA_MODES``): 1 energy
    #: only, 2 carrier sense only, 3 either, the reset value
    cca_mode: int = mac.CCA_MODE_RESET

    def __post_init__(self) -> None:
        for name in ("d0_m", "exponent", "coherence_s", "gamma_t"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"channel {name}={v!r}: expected a finite number > 0")
        for name in ("shadowing_db", "fading_db", "measurement_db"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"channel {name}={v!r}: expected a finite σ ≥ 0")
        if not math.isfinite(self.cca_dbm):
            raise ParameterError(f"channel cca_dbm={self.cca_dbm!r}: expected a finite dBm")
        if self.cca_mode not in mac.CCA_MODES:
            raise ParameterError(f"channel cca_mode={self.cca_mode!r}: expected one of "
                                 f"{', '.join(map(str, mac.CCA_MODES))}")
        if self.packet_bytes < 1:
            raise ParameterError(f"channel packet_bytes={self.packet_bytes}: expected ≥ 1")


@dataclass(frozen=True)
class Evaluation:
    """One evaluation; matrices are [transmitter i, receiver j], diagonal NaN / False."""

    rss_dbm: np.ndarray  # true R_ij = P_i G_ij + η, dBm
    measured_dbm: np.ndarray  # what receiver j's radio measures of i, dBm (before the register)
    cir_db: np.ndarray  # γ_ij in dB
    snr_db: np.ndarray  # P_i G_ij / η in dB
    delivered: np.ndarray  # bool


@dataclass(frozen=True)
class PacketEvaluation:
    """One packet at every receiver j (index = receiver; the sender's own entry NaN / False)."""

    rss_dbm: np.ndarray
    measured_dbm: np.ndarray
    cir_db: np.ndarray  # the SINR against the overlapping transmissions and the noise floor
    snr_db: np.ndarray
    delivered: np.ndarray


def prr_oqpsk(snr_db: npt.ArrayLike, packet_bytes: int) -> np.ndarray:
    """Packet reception ratio of IEEE 802.15.4 2.4 GHz O-QPSK (802.15.4-2006 Annex E, E.4.1.8).

    BER = (8/15)(1/16) Σ_{k=2}^{16} (−1)^k C(16,k) exp(20·SNR·(1/k − 1)), PRR = (1 − BER)^(8L).
    """
    snr = 10.0 ** (np.asarray(snr_db, dtype=float) / 10.0)
    k = np.arange(2, 17)
    terms = ((-1.0) ** k * comb(16, k)) * np.exp(20.0 * snr[..., None] * (1.0 / k - 1.0))
    ber = np.clip((8.0 / 15.0) * (1.0 / 16.0) * terms.sum(axis=-1), 0.0, 0.5)
    return (1.0 - ber) ** (8 * packet_bytes)


class Medium:
    """The channel of ``n`` radios; shadowing is drawn once from ``rng`` at construction.

    ``tx_gain_db``/``rx_gain_db`` model heterogeneous radios (the thesis' α_i, β_i in dB, or the
    antenna asymmetries of Table 5.2); they break reciprocity of the whole link on purpose.
    """

    def __init__(
        self,
        n: int,
        params: ChannelParams | None = None,
        rng: np.random.Generator | None = None,
        tx_gain_db: npt.ArrayLike | None = None,
        rx_gain_db: npt.ArrayLike | None = None,
    ) -> None:
        if n < 1:
            raise ParameterError(f"medium n={n}: expected ≥ 1 radio")
        self.n = n
        self.params = params if params is not None else ChannelParams()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.shadowing_db = reciprocal_shadowing_db(n, self.params.shadowing_db, self.rng)
        self.fading_db = np.zeros((n, n))
        self.tx_gain_db = self._per_node("tx_gain_db", tx_gain_db)
        self.rx_gain_db = self._per_node("rx_gain_db", rx_gain_db)

    def _per_node(self, name: str, v: npt.ArrayLike | None) -> np.ndarray:
        a = np.zeros(self.n) if v is None else np.asarray(v, dtype=float)
        if a.shape != (self.n,) or not np.all(np.isfinite(a)):
            raise ParameterError(f"medium {name}: expected {self.n} finite values, got {a!r}")
        return a

    def advance(self, dt_s: float) -> None:
        """Move the temporal fading on by dt_s (no-op when fading_db is 0)."""
        p = self.params
        if p.fading_db > 0:
            self.fading_db = fading_step_db(self.fading_db, dt_s, p.coherence_s, p.fading_db, self.rng)

    def gains_db(self, positions_m: npt.ArrayLike, rows: npt.ArrayLike | None = None) -> np.ndarray:
        """G_ij in dB for a 0 dBm transmitter; distances below d_0 count as d_0. ``rows``: only
        those transmitters' rows (an airtime model needs a few rows per packet, not N²)."""
        pos = np.asarray(positions_m, dtype=float)
        if pos.ndim != 2 or pos.shape[0] != self.n or pos.shape[1] not in (2, 3):
            raise ParameterError(f"positions_m: expected shape ({self.n}, 2|3), got {pos.shape}")
        if not np.all(np.isfinite(pos)):
            raise ParameterError("positions_m: every coordinate must be finite")
        idx = slice(None) if rows is None else np.asarray(rows, dtype=int).ravel()
        p = self.params
        d2 = np.zeros((self.n, self.n) if rows is None else (len(pos[idx]), self.n))
        for k in range(pos.shape[1]):
            diff = pos[idx, None, k] - pos[None, :, k]
            d2 += diff * diff
        np.maximum(d2, p.d0_m**2, out=d2)
        g = np.log10(d2 / p.d0_m**2)  # 10η log10(d/d_0) = 5η log10(d²/d_0²)
        g *= -5.0 * p.exponent
        g += p.r0_dbm
        g += self.shadowing_db[idx]
        if p.fading_db > 0:
            g += self.fading_db[idx]
        return g + self.tx_gain_db[idx, None] + self.rx_gain_db

    def sensed_dbm(self, positions_m: npt.ArrayLike, node: int, on_air: npt.ArrayLike,
                   tx_dbm: npt.ArrayLike) -> float:
        """What ``node``'s radio reads (RSS with the noise floor) while ``on_air`` transmit at
        ``tx_dbm``: the energy a CCA compares with its threshold."""
        g = self.gains_db(positions_m, on_air)[:, node]
        s_mw = np.sum(10.0 ** ((np.asarray(tx_dbm, float) + g) / 10.0))
        return float(10.0 * np.log10(s_mw + 10.0 ** (self.params.noise_floor_dbm / 10.0)))

    def cca_busy(self, positions_m: npt.ArrayLike, node: int, on_air: npt.ArrayLike,
                 tx_dbm: npt.ArrayLike, synced: npt.ArrayLike) -> bool:
        """Does ``node``'s CCA find the channel busy while ``on_air`` transmit at ``tx_dbm``?

        Energy (modes 1, 3): their summed power with the noise floor reaches ``cca_dbm``. Carrier
        (modes 2, 3): the radio is receiving a frame, one whose synchronisation header is over
        (``synced``), above the sensitivity and at an SINR the receiver locks on (≥ γ_t). That is
        the CC2420's default: it defers to every frame it could decode, not only to loud ones."""
        nodes = np.asarray(on_air, dtype=int).ravel()
        p = self.params
        if nodes.size == 0:
            return False
        g = self.gains_db(positions_m, nodes)[:, node]
        s_mw = 10.0 ** ((np.asarray(tx_dbm, float) + g) / 10.0)
        eta_mw = 10.0 ** (p.noise_floor_dbm / 10.0)
        total_mw = s_mw.sum()
        if p.cca_mode != 2 and 10.0 * math.log10(total_mw + eta_mw) >= p.cca_dbm:
            return True
        if p.cca_mode == 1:
            return False
        lock = (10.0 * np.log10(s_mw + eta_mw) >= p.sensitivity_dbm) & (
            s_mw >= p.gamma_t * (total_mw - s_mw + eta_mw))
        return bool(np.any(lock & np.asarray(synced, bool)))

    def evaluate_packet(
        self,
        positions_m: npt.ArrayLike,
        sender: int,
        tx_dbm: float,
        overlapping: npt.ArrayLike = (),
        overlapping_dbm: npt.ArrayLike = (),
    ) -> PacketEvaluation:
        """One packet of ``sender`` at every receiver, with the transmissions that overlapped it
        in time (``overlapping`` nodes at ``overlapping_dbm``) as the interference. A receiver
        that was itself transmitting hears nothing (half duplex). The airtime model's
        counterpart of :meth:`evaluate`."""
        others = np.asarray(overlapping, dtype=int).ravel()
        rows = self.gains_db(positions_m, np.r_[sender, others])
        s_mw = 10.0 ** ((tx_dbm + rows[0]) / 10.0)
        s_mw[sender] = 0.0
        interference = np.zeros(self.n)
        if others.size:
            i_mw = 10.0 ** ((np.asarray(overlapping_dbm, float)[:, None] + rows[1:]) / 10.0)
            i_mw[np.arange(others.size), others] = 0.0  # a radio's own signal is not its interference
            interference = i_mw.sum(axis=0)
        rss, measured, cir, snr, delivered = self._judge(s_mw, interference)
        delivered[sender] = False
        delivered[others] = False  # half duplex: a radio on air hears nothing else
        for row in (rss, measured, cir, snr):
            row[sender] = np.nan
        return PacketEvaluation(rss, measured, cir, snr, delivered)

    def _judge(
        self, s_mw: np.ndarray, interference_mw: np.ndarray, heard: np.ndarray | bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """RSS, measured RSS, CIR, SNR (dB) and delivery from received and interfering power (mW),
        for one packet's row or every link: the one rule both evaluations share. Draws the
        measurement noise, then the reception curve, in that order."""
        p = self.params
        eta_mw = 10.0 ** (p.noise_floor_dbm / 10.0)
        with np.errstate(divide="ignore"):
            rss = 10.0 * np.log10(s_mw + eta_mw)
            cir = 10.0 * np.log10(s_mw / (interference_mw + eta_mw))
            snr = 10.0 * np.log10(s_mw / eta_mw)
        measured = rss.copy()
        if p.measurement_db > 0:
            measured = rss + self.rng.normal(0.0, p.measurement_db, size=rss.shape)
        delivered = heard & (rss >= p.sensitivity_dbm) & (cir >= 10.0 * math.log10(p.gamma_t))
        if p.prr_curve:
            delivered &= self.rng.random(delivered.shape) < prr_oqpsk(snr, p.packet_bytes)
        return rss, measured, cir, snr, delivered

    @property
    def draws(self) -> bool:
        """Does :meth:`evaluate` draw random numbers (measurement noise, the reception curve)? Then
        each evaluation is one draw per link, and a caller must not read a link of it twice."""
        return self.params.measurement_db > 0 or self.params.prr_curve

    def evaluate(self, positions_m: npt.ArrayLike, tx_dbm: npt.ArrayLike) -> Evaluation:
        """RSS, measured RSS, CIR, SNR and delivery for every link; NaN tx_dbm = silent node."""
        tx = np.asarray(tx_dbm, dtype=float)
        if tx.shape != (self.n,):
            raise ParameterError(f"tx_dbm: expected {self.n} values, got shape {tx.shape}")
        if np.any(np.isinf(tx)):
            raise ParameterError("tx_dbm: use NaN, not inf, for a silent node")
        active = ~np.isnan(tx)
        g_db = self.gains_db(positions_m)
        s_mw = np.where(active[:, None], 10.0 ** ((np.nan_to_num(tx)[:, None] + g_db) / 10.0), 0.0)
        np.fill_diagonal(s_mw, 0.0)
        interference = s_mw.sum(axis=0)[None, :] - s_mw
        rss_dbm, measured, cir_db, snr_db, delivered = self._judge(s_mw, interference, active[:, None])
        off = ~np.eye(self.n, dtype=bool)
        silent = ~(active[:, None] & off)
        for m in (rss_dbm, measured, cir_db, snr_db):
            m[silent] = np.nan
        delivered &= off
        return Evaluation(rss_dbm, measured, cir_db, snr_db, delivered)
