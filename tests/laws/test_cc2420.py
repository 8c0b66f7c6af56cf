"""The CC2420 register model against its datasheet numbers."""

from __future__ import annotations

import numpy as np
import pytest

from swarmlink.errors import ParameterError
from swarmlink.laws import cc2420


@pytest.mark.parametrize(("level", "dbm", "ma"), cc2420.PA_TABLE)
def test_datasheet_points_exact(level: int, dbm: float, ma: float) -> None:
    assert cc2420.pa_level_to_dbm(level) == dbm
    assert cc2420.tx_current_ma(level) == ma


def test_between_points_linear_and_monotone() -> None:
    assert cc2420.pa_level_to_dbm(5) == pytest.approx(-20.0)  # halfway between 3 (−25) and 7 (−15)
    assert cc2420.tx_current_ma(29) == pytest.approx((16.5 + 17.4) / 2)
    assert np.all(np.diff(cc2420.PA_DBM[3:]) > 0) and np.all(np.diff(cc2420.PA_MA[3:]) > 0)
    assert cc2420.pa_level_to_dbm(0) == cc2420.pa_level_to_dbm(3)  # uncharacterised: as level 3
    for bad in (-1, 32, 3.0):
        with pytest.raises(ParameterError, match="pa_level"):
            cc2420.pa_level_to_dbm(bad)  # type: ignore[arg-type]


def test_quantise_nearest_within_half_step() -> None:
    t = np.linspace(-25, 0, 2001)
    lv = cc2420.quantise_dbm(t)
    assert lv.min() >= 3 and lv.max() == 31
    err = np.abs(cc2420.PA_DBM[lv] - t)
    assert err.max() <= 1.25 + 1e-9  # half of the widest step (levels 3..7, 2.5 dB per level)
    assert cc2420.quantise_dbm(-40.0) == 3 and cc2420.quantise_dbm(5.0) == 31
    assert cc2420.quantise_dbm(-10.0) == 11


def test_rssi_register_semantics() -> None:
    # RSSI_VAL = dBm − RSSI_OFFSET, RSSI_OFFSET ≈ −45 (datasheet §23)
    assert int(cc2420.rssi_register(-70.0)) == -25
    assert float(cc2420.rssi_dbm_from_register(-25)) == -70.0
    assert float(cc2420.rssi_dbm_from_register(cc2420.rssi_register(-70.4))) == -70.0
    assert int(cc2420.rssi_register(-300.0)) == -128  # int8 floor
    assert not cc2420.cca_clear(-70.0) and cc2420.cca_clear(-80.0)  # CCA_THR −32 → −77 dBm



def test_register_dbm_is_the_register_round_trip_for_one_reading() -> None:
    """The float path a node takes per packet gives what the array laws give, at the half-dB ties
    (both round half to even) and beyond the 8-bit register's ends."""
    readings = np.r_[np.arange(-200.0, 120.0, 0.25), -1e9, 1e9]
    want = cc2420.rssi_dbm_from_register(cc2420.rssi_register(readings))
    got = [cc2420.register_dbm(float(p)) for p in readings]
    assert got == want.tolist()
    assert cc2420.register_dbm(-44.5) == -45.0 and cc2420.register_dbm(-43.5) == -43.0  # ties even

def test_lqi_mapping_ends() -> None:
    assert list(cc2420.lqi_from_sinr_db([-5, 0, 10, 20, 40])) == [50, 50, 80, 110, 110]


def test_energy_in_mj() -> None:
    m = cc2420.EnergyMeter()
    assert m.transmit(31, 1.0) == pytest.approx(3.0 * 17.4)  # V · mA · s = mJ
    assert m.receive(2.0) == pytest.approx(3.0 * 18.8 * 2)
    assert m.energy_mJ == pytest.approx(52.2 + 112.8)
    assert m.tx_s == 1.0 and m.rx_s == 2.0
    with pytest.raises(ParameterError, match="duration_s"):
        m.receive(-1.0)
    with pytest.raises(ParameterError, match="supply_v"):
        cc2420.EnergyMeter(supply_v=5.0)
    assert cc2420.PACKET_AIRTIME_S == pytest.approx(40 * 8 / 250e3)
