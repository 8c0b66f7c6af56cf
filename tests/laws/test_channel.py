"""The RF medium: reciprocity, CIR as in (5.1.1), delivery rules, vectorised shapes."""

from __future__ import annotations

import numpy as np
import pytest

from swarmlink.errors import ParameterError
from swarmlink.laws import power as pw
from swarmlink.laws.channel import ChannelParams, Medium, prr_oqpsk


def _medium(n: int = 6, **kw) -> Medium:
    return Medium(n, ChannelParams(**kw), np.random.default_rng(4))


def test_gains_reciprocal_and_log_distance() -> None:
    m = _medium(shadowing_db=2.0)
    pos = np.random.default_rng(0).uniform(-5, 5, (6, 2))
    g = m.gains_db(pos)
    assert np.allclose(g, g.T)
    m0 = _medium(shadowing_db=0.0)
    pos = np.array([[0, 0], [1.0, 0], [100, 0], [200, 0], [300, 0], [400, 0]])
    g0 = m0.gains_db(pos)
    assert g0[0, 1] == pytest.approx(-39.0 - 20 * np.log10(1.0 / 0.1))  # R_0 − 10η log10(d/d_0)
    assert g0[2, 4] == pytest.approx(-39.0 - 20 * np.log10(200 / 0.1))


def test_cir_is_the_thesis_matrix() -> None:
    m = _medium(5, noise_floor_dbm=-80.0)
    pos = np.random.default_rng(1).uniform(-3, 3, (5, 2))
    tx = np.array([-5.0, 0.0, -10.0, -3.0, -7.0])
    ev = m.evaluate(pos, tx)
    G = 10 ** (m.gains_db(pos) / 10)
    np.fill_diagonal(G, 0)
    cir = pw.cir_matrix(10 ** (tx / 10), G, 10 ** (-80 / 10))
    off = ~np.eye(5, dtype=bool)
    assert np.allclose(ev.cir_db[off], 10 * np.log10(cir[off]))
    assert np.allclose(ev.rss_dbm[off], 10 * np.log10(pw.rss_matrix(10 ** (tx / 10), G, 1e-8)[off]))
    assert np.array_equal(ev.rss_dbm, ev.measured_dbm, equal_nan=True)  # σ_ν = 0


def test_delivery_needs_sensitivity_and_cir() -> None:
    m = _medium(3, shadowing_db=0.0, gamma_t=0.1)
    # node 2 is 200 m away: below −95 dBm from 0 dBm (−39 − 20·log10(2000) = −105)
    pos = np.array([[0, 0], [1, 0], [200, 0]], dtype=float)
    ev = m.evaluate(pos, np.array([0.0, 0.0, 0.0]))
    assert ev.delivered[0, 1] and ev.delivered[1, 0]
    assert not ev.delivered[0, 2] and ev.rss_dbm[0, 2] < -95
    # a loud interferer next to the receiver kills a weak link: CIR < γ_t
    pos = np.array([[0, 0], [3, 0], [3.2, 0]], dtype=float)
    ev = m.evaluate(pos, np.array([-25.0, 0.0, 0.0]))
    assert ev.cir_db[0, 1] < -10 and not ev.delivered[0, 1]
    assert not ev.delivered.diagonal().any()


def test_silent_node_neither_sends_nor_interferes() -> None:
    m = _medium(3, shadowing_db=0.0)
    pos = np.array([[0, 0], [1, 0], [1.1, 0]], dtype=float)
    ev = m.evaluate(pos, np.array([-10.0, np.nan, np.nan]))
    assert ev.delivered[0, 1] and not ev.delivered[1].any()
    assert np.isnan(ev.rss_dbm[1, 0])
    assert ev.cir_db[0, 1] == pytest.approx(ev.snr_db[0, 1])


def test_measurement_noise_and_fading() -> None:
    m = _medium(40, measurement_db=1.0, fading_db=3.0, coherence_s=0.5)
    pos = np.random.default_rng(2).uniform(-10, 10, (40, 2))
    ev = m.evaluate(pos, np.zeros(40))
    assert np.nanstd(ev.measured_dbm - ev.rss_dbm) == pytest.approx(1.0, rel=0.1)
    g0 = m.gains_db(pos)
    m.advance(5.0)
    assert not np.allclose(m.gains_db(pos), g0)
    assert np.allclose(m.gains_db(pos), m.gains_db(pos).T)


def test_prr_curve() -> None:
    snr = np.linspace(-5, 15, 41)
    prr = prr_oqpsk(snr, 40)
    assert np.all(np.diff(prr) >= -1e-12)
    assert prr[0] < 1e-6 and prr[-1] > 0.999
    m = _medium(2, shadowing_db=0.0, prr_curve=True, noise_floor_dbm=-60.0)
    pos = np.array([[0, 0], [2.0, 0]])
    # SNR = −39 − 26 + 0 + 60 ≈ −5 dB: the curve drops every packet
    assert not m.evaluate(pos, np.zeros(2)).delivered.any()


def test_bad_arguments() -> None:
    m = _medium(3)
    with pytest.raises(ParameterError, match="positions_m"):
        m.evaluate(np.zeros((2, 2)), np.zeros(3))
    with pytest.raises(ParameterError, match="tx_dbm"):
        m.evaluate(np.zeros((3, 2)), np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ParameterError, match="exponent"):
        ChannelParams(exponent=0.0)
    with pytest.raises(ParameterError, match="tx_gain_db"):
        Medium(3, tx_gain_db=[0.0, 1.0])


def test_thousand_nodes_vectorised() -> None:
    m = _medium(1000)
    ev = m.evaluate(np.random.default_rng(0).uniform(0, 100, (1000, 2)), np.full(1000, -10.0))
    assert ev.delivered.shape == (1000, 1000) and ev.cir_db.shape == (1000, 1000)


def test_one_packet_against_every_other_radio_is_the_cdma_evaluation() -> None:
    """evaluate_packet with all the others overlapping is 5.1.1's row of evaluate()."""
    m = _medium(5)
    pos = np.random.default_rng(1).uniform(0, 30, (5, 3))
    tx = np.array([0.0, -5.0, -10.0, -3.0, -1.0])
    full = m.evaluate(pos, tx)
    one = m.evaluate_packet(pos, 1, tx[1], [0, 2, 3, 4], tx[[0, 2, 3, 4]])
    for a, b in ((one.rss_dbm, full.rss_dbm[1]), (one.cir_db, full.cir_db[1])):
        assert np.allclose(a, b, equal_nan=True)
    assert not one.delivered.any()  # half duplex: every other radio was on air itself
    alone = m.evaluate_packet(pos, 1, tx[1])
    assert np.allclose(alone.cir_db, alone.snr_db, equal_nan=True)  # nothing overlapped: CIR = SNR
    expect = (alone.rss_dbm >= m.params.sensitivity_dbm) & (alone.cir_db >= 10 * np.log10(m.params.gamma_t))
    assert np.array_equal(alone.delivered, expect) and 0 < expect.sum() < 4  # node 3 is out of range
    assert m.sensed_dbm(pos, 0, [], []) == pytest.approx(m.params.noise_floor_dbm)
    assert m.sensed_dbm(pos, 0, [1], [tx[1]]) == pytest.approx(alone.rss_dbm[0])


@pytest.mark.parametrize(("mode", "quiet", "faint", "faint_unsynced", "two_faint", "loud"), [
    (1, False, False, False, False, True),
    (2, False, True, False, False, True),
    (3, False, True, False, False, True),
])
def test_cca_busy_on_energy_on_a_frame_it_could_receive_or_either(
        mode, quiet, faint, faint_unsynced, two_faint, loud) -> None:
    """At node 0: node 1 arrives at −88.5 dBm (below the −77 dBm energy threshold, above the
    −95 dBm sensitivity), node 2 likewise from the other side, node 3 at −47 dBm. Two faint
    frames at equal power: neither can be locked on (SINR 0 dB < γ_t = 3 dB), and together they
    are still 8 dB short of the energy threshold, so no mode defers to them."""
    m = Medium(4, ChannelParams(r0_dbm=-5.0, gamma_t=2.0, shadowing_db=0.0, cca_mode=mode))
    pos = np.array([[0.0, 0.0], [1500.0, 0.0], [-1500.0, 0.0], [20.0, 0.0]])
    assert m.sensed_dbm(pos, 0, [1], [0.0]) == pytest.approx(-88.2, abs=0.1)  # with the noise floor
    assert m.cca_busy(pos, 0, [], [], []) is quiet
    assert m.cca_busy(pos, 0, [1], [0.0], [True]) is faint
    assert m.cca_busy(pos, 0, [1], [0.0], [False]) is faint_unsynced  # preamble not over yet
    assert m.cca_busy(pos, 0, [1, 2], [0.0, 0.0], [True, True]) is two_faint
    assert m.cca_busy(pos, 0, [3], [0.0], [True]) is loud


def test_cca_mode_is_checked() -> None:
    with pytest.raises(ParameterError, match="cca_mode"):
        ChannelParams(cca_mode=0)


def test_gain_rows_are_the_rows_of_the_full_matrix() -> None:
    m = _medium(6)
    pos = np.random.default_rng(2).uniform(0, 100, (6, 2))
    assert np.allclose(m.gains_db(pos, [4, 1]), m.gains_db(pos)[[4, 1]])
