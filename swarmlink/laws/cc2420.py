"""The CC2420 (MicaZ) radio at register level: PA_LEVEL, RSSI, LQI, sensitivity, CCA, energy.

Numbers are from the Chipcon/TI CC2420 datasheet (SWRS041, rev. B / 1.4); each constant names its
table or section. Between the eight characterised PA_LEVEL points (Table 9) output power and current
are interpolated linearly in the index; levels 0–2 are not characterised and read as level 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from swarmlink.errors import ParameterError

# Datasheet Table 9 "Output power settings and typical current consumption @ 2.45 GHz":
# TXCTRL.PA_LEVEL -> output power (dBm) -> current consumption (mA).
PA_TABLE: tuple[tuple[int, float, float], ...] = (
    (3, -25.0, 8.5),
    (7, -15.0, 9.9),
    (11, -10.0, 11.2),
    (15, -7.0, 12.5),
    (19, -5.0, 13.9),
    (23, -3.0, 15.2),
    (27, -1.0, 16.5),
    (31, 0.0, 17.4),
)
PA_LEVEL_MIN = 3  # lowest characterised TXCTRL.PA_LEVEL (Table 9); 0..2 behave as 3 here
PA_LEVEL_MAX = 31  # TXCTRL.PA_LEVEL is a 5-bit field (datasheet §"TXCTRL register")
TX_DBM_MIN = -25.0  # dBm at PA_LEVEL 3 (Table 9)
TX_DBM_MAX = 0.0  # dBm at PA_LEVEL 31 (Table 9)
RX_CURRENT_MA = 18.8  # receive mode current, mA (datasheet Table 3 / §4 "Electrical specs")
IDLE_CURRENT_MA = 0.426  # idle mode (oscillator on), mA (datasheet §4)
SUPPLY_V = 3.0  # MicaZ: two AA cells, 3.0 V nominal (the CC2420 runs 2.1–3.6 V, datasheet §4)
RSSI_OFFSET_DB = -45.0  # P = RSSI_VAL + RSSI_OFFSET, "approximately −45" (datasheet §23 RSSI)
RSSI_VAL_MIN = -128  # RSSI.RSSI_VAL is 8-bit two's complement (datasheet §23)
RSSI_VAL_MAX = 127
SENSITIVITY_DBM = -95.0  # receiver sensitivity, 1 % PER, typical (datasheet Table 4)
CCA_THR_RESET = -32  # RSSI.CCA_THR reset value, RSSI_VAL units: −32 − 45 = −77 dBm (§23, §25)
CORR_MAX = 110  # CORR value of a maximum-quality frame, "around 110" (datasheet §19 LQI)
CORR_MIN = 50  # CORR value of the worst frame the radio detects, "around 50" (datasheet §19)
LQI_SNR_SPAN_DB = 20.0  # our mapping: CORR rises linearly over 0..20 dB SINR (datasheet gives none)

_LEVELS = np.arange(PA_LEVEL_MAX + 1)
_PTS = np.array([p[0] for p in PA_TABLE], dtype=float)
PA_DBM = np.interp(_LEVELS, _PTS, [p[1] for p in PA_TABLE])  # dBm per PA_LEVEL 0..31
PA_MA = np.interp(_LEVELS, _PTS, [p[2] for p in PA_TABLE])  # mA per PA_LEVEL 0..31


def _level(pa_level: int) -> int:
    if not (isinstance(pa_level, int | np.integer) and 0 <= pa_level <= PA_LEVEL_MAX):
        raise ParameterError(f"pa_level={pa_level!r}: expected an integer 0..{PA_LEVEL_MAX}")
    return int(pa_level)


def pa_level_to_dbm(pa_level: int) -> float:
    """Output power of TXCTRL.PA_LEVEL (Table 9, interpolated in the index)."""
    return float(PA_DBM[_level(pa_level)])


def tx_current_ma(pa_level: int) -> float:
    """Transmit current at TXCTRL.PA_LEVEL (Table 9, interpolated in the index)."""
    return float(PA_MA[_level(pa_level)])


def quantise_dbm(tx_dbm: npt.ArrayLike) -> np.ndarray:
    """The PA_LEVEL (3..31) whose output is nearest to tx_dbm; ties go to the lower level.

    Below −25 dBm gives 3, above 0 dBm gives 31. The worst error inside the range is half the
    widest step: 1.25 dB between levels 3 and 7.
    """
    t = np.asarray(tx_dbm, dtype=float)
    if np.any(np.isnan(t)):
        raise ParameterError("tx_dbm: NaN cannot be quantised to a PA_LEVEL")
    cand = PA_DBM[PA_LEVEL_MIN:]
    err = np.abs(t[..., None] - cand)
    return np.argmin(err, axis=-1) + PA_LEVEL_MIN


def rssi_register(rssi_dbm: npt.ArrayLike) -> np.ndarray:
    """RSSI.RSSI_VAL the radio reads for an input power: round(dBm − RSSI_OFFSET), int8 (§23)."""
    v = np.rint(np.asarray(rssi_dbm, dtype=float) - RSSI_OFFSET_DB)
    return np.clip(v, RSSI_VAL_MIN, RSSI_VAL_MAX).astype(np.int16)


def rssi_dbm_from_register(rssi_val: npt.ArrayLike) -> np.ndarray:
    """What firmware computes from the register: P = RSSI_VAL + RSSI_OFFSET (§23)."""
    return np.asarray(rssi_val, dtype=float) + RSSI_OFFSET_DB


def register_dbm(rssi_dbm: float) -> float:
    """:func:`rssi_dbm_from_register` of :func:`rssi_register` for one reading, in floats: a
    node reads one register per packet, where numpy's call overhead is most of the cost. Python's
    ``round`` rounds half to even, as ``np.rint`` does."""
    return min(max(round(rssi_dbm - RSSI_OFFSET_DB), RSSI_VAL_MIN), RSSI_VAL_MAX) + RSSI_OFFSET_DB


def lqi_from_sinr_db(sinr_db: npt.ArrayLike) -> np.ndarray:
    """The CORR byte the CC2420 appends (MicaZ's LQI), from link SINR in dB.

    The datasheet (§19) gives only the ends: ≈110 at best quality, ≈50 at the worst detectable
    frame. Our mapping: linear from 50 at 0 dB to 110 at 20 dB SINR, clipped.
    """
    x = np.clip(np.asarray(sinr_db, dtype=float) / LQI_SNR_SPAN_DB, 0.0, 1.0)
    return np.rint(CORR_MIN + (CORR_MAX - CORR_MIN) * x).astype(np.int16)


def cca_clear(rssi_dbm: float, cca_thr: int = CCA_THR_RESET) -> bool:
    """Clear channel assessment mode 1: clear when RSSI_VAL < CCA_THR (datasheet §25)."""
    return int(rssi_register(rssi_dbm)) < cca_thr


@dataclass
class EnergyMeter:
    """Charge drawn by the radio, integrated per state; energy_mJ = V·∫I dt at ``supply_v``."""

    supply_v: float = SUPPLY_V
    energy_mJ: float = 0.0
    tx_s: float = 0.0
    rx_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.supply_v) and 2.1 <= self.supply_v <= 3.6):
            raise ParameterError(f"supply_v={self.supply_v!r}: the CC2420 runs on 2.1–3.6 V")

    def transmit(self, pa_level: int, duration_s: float) -> float:
        """Charge one transmission at PA_LEVEL for duration_s; returns the mJ it cost."""
        self.tx_s += _duration(duration_s)
        return self._add(tx_current_ma(pa_level), duration_s)

    def receive(self, duration_s: float) -> float:
        """Charge time spent listening (RX current); returns the mJ it cost."""
        self.rx_s += _duration(duration_s)
        return self._add(RX_CURRENT_MA, duration_s)

    def _add(self, current_ma: float, duration_s: float) -> float:
        mj = self.supply_v * current_ma * duration_s  # V · mA · s = mJ
        self.energy_mJ += mj
        return mj


def _duration(duration_s: float) -> float:
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ParameterError(f"duration_s={duration_s!r}: expected a finite time ≥ 0")
    return duration_s


PACKET_BYTES = 40  # our data packet on air: PHY header 6 B + MAC 11 B + payload 21 B + FCS 2 B
AIR_RATE_BPS = 250_000  # IEEE 802.15.4 2.4 GHz O-QPSK bit rate (datasheet §1)
PACKET_AIRTIME_S = PACKET_BYTES * 8 / AIR_RATE_BPS  # 1.28 ms on air per packet
