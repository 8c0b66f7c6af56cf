"""swarmlink.power against the thesis' numbers (§5.1.4, §5.2.4) and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmlink.errors import ParameterError
from swarmlink.laws import power as pw


def test_r_t_bound_is_the_thesis_0_1333() -> None:
    # §5.1.4: X = 3·0.3/(0.3 + 2·0.6) = 0.6; (0.1 + 0.05(0.6 − 1))/0.6 = 0.08/0.6
    assert pw.r_t_bound(pw.R_MIN, pw.ETA, 4, pw.G_MIN, pw.G_MAX) == pytest.approx(0.08 / 0.6)
    assert round(pw.r_t_bound(0.1, 0.05, 4, 0.3, 0.6), 4) == 0.1333


def test_capacity_formula_5_1_8_gives_6_472_not_the_printed_6_417() -> None:
    n = pw.capacity_feasible(pw.G_MIN, pw.G_MAX, pw.P_MAX, pw.GAMMA_T, pw.ETA)
    assert n == pytest.approx(1 + 11 * 0.5 - 0.05 / 1.8)
    assert round(n, 3) == 6.472
    # the printed 6.417 divides η by G_max alone
    assert round(1 + 11 * 0.5 - 0.05 / 0.6, 3) == 6.417
    # 5.1.7 is tighter: P_min/P_max scales the gain ratio
    assert pw.capacity_connectivity_guaranteed(0.1, 3, 0.3, 0.6, 0.1, 0.05) < n


def test_cir_matrix_by_hand() -> None:
    P = np.array([1.0, 2.0, 3.0])
    G = np.array([[0, 0.5, 0.4], [0.3, 0, 0.6], [0.2, 0.1, 0]])
    cir = pw.cir_matrix(P, G, 0.05)
    # γ_01 = P0 G01 / (P2 G21 + η)
    assert cir[0, 1] == pytest.approx(1.0 * 0.5 / (3.0 * 0.1 + 0.05))
    assert cir[2, 0] == pytest.approx(3.0 * 0.2 / (2.0 * 0.3 + 0.05))
    assert np.all(np.isnan(np.diag(cir)))
    assert pw.rss_matrix(P, G, 0.05)[1, 2] == pytest.approx(2.0 * 0.6 + 0.05)


def test_optimal_gamma() -> None:
    assert pw.optimal_gamma_t(5) == 0.25
    with pytest.raises(ParameterError):
        pw.optimal_gamma_t(1)


@given(st.floats(-50, 50), st.floats(-50, 50))
def test_f_lipschitz_constants(a: float, b: float) -> None:
    # Remark 5.2.4: f_L has 0.3, f_S has 0.5 — both ≤ 1 as (5.2.8) needs
    assert abs(pw.f_linear(a) - pw.f_linear(b)) <= 0.3 * abs(a - b) + 1e-12
    assert abs(pw.f_sigmoid(a) - pw.f_sigmoid(b)) <= 0.5 * abs(a - b) + 1e-12


def test_sigmoid_is_the_thesis_formula() -> None:
    a = np.linspace(-10, 10, 41)
    assert np.allclose(pw.f_sigmoid(a), 2 * (-0.5 + 1 / (1 + np.exp(-a))))


@pytest.mark.parametrize("name", ["decentralised_linear", "decentralised_sigmoid"])
def test_fig_5_8_from_10_to_within_1pct_of_50_in_50_steps(name: str) -> None:
    # Fig 5.8: C = 50, p(0) = 10; with PT_m − R_mi = 0 the decentralised law is p ← p + f(C − p)
    law = pw.make_law(name, r_t=50.0, p_min=-100, p_max=100)
    p = np.array([10.0])
    obs = pw.Observation(server_tx_dbm=0.0, rssi_from_server_dbm=0.0)
    for _ in range(50):
        p = law.step(p, obs)
    assert abs(p[0] - 50.0) <= 0.5


def test_direct_is_exact_in_one_step_on_a_reciprocal_channel() -> None:
    rng = np.random.default_rng(3)
    d = rng.uniform(0.5, 5, 7)
    s = pw.reciprocal_shadowing_db(8, 2.0, rng)[0, 1:]  # server 0 to clients 1..7
    pt_m = -3.0
    r_mi = pw.path_loss_rss_dbm(-39.0 + pt_m, d, 2.2, 0.1, s)
    law = pw.make_law("direct", r_t=-70.0, p_min=-25, p_max=0)
    pt = law.step(np.zeros(7), pw.Observation(server_tx_dbm=pt_m, rssi_from_server_dbm=r_mi))
    r_im = pw.path_loss_rss_dbm(-39.0 + pt, d, 2.2, 0.1, s)
    inside = (pt > -25) & (pt < 0)
    assert inside.sum() >= 3
    assert np.allclose(r_im[inside], -70.0, atol=1e-9)


def test_centralised_converges_and_clamps() -> None:
    law = pw.make_law("centralised_linear", r_t=-70.0, p_min=-25, p_max=0)
    loss = 60.0
    p = np.array([0.0])
    for _ in range(60):
        p = law.step(p, pw.Observation(rssi_at_server_dbm=p - loss))
    assert p[0] == pytest.approx(-10.0, abs=1e-6)
    far = law.step(np.array([0.0]), pw.Observation(rssi_at_server_dbm=-90.0))
    assert far[0] == 0.0  # clamped at P_max


def test_missing_observation_names_it() -> None:
    law = pw.make_law("decentralised_sigmoid", r_t=-70.0, p_min=-25, p_max=0)
    with pytest.raises(ParameterError, match="rssi_from_server_dbm"):
        law.step(np.array([0.0]), pw.Observation(server_tx_dbm=0.0))


def test_registry() -> None:
    assert set(pw.LAWS) == {
        "fixed", "all_to_all", "centralised_linear", "centralised_sigmoid",
        "decentralised_linear", "decentralised_sigmoid", "direct",
    }
    assert all(issubclass(c, pw.PowerLaw) and c.name == n for n, c in pw.LAWS.items())
    with pytest.raises(ParameterError, match="warp"):
        pw.make_law("warp", r_t=0, p_min=0, p_max=1)
    with pytest.raises(ParameterError, match=r"a=0\.5"):
        pw.make_law("all_to_all", r_t=0.2, p_min=0.1, p_max=3, a=0.5)
    with pytest.raises(ParameterError, match="p_min"):
        pw.make_law("direct", r_t=-70, p_min=0, p_max=-25)


def test_all_to_all_fig_5_3_converges_with_every_constraint_met() -> None:
    rng = np.random.default_rng(0)
    G = pw.random_gains(4, rng)
    law = pw.make_law("all_to_all", r_t=0.2, p_min=pw.P_MIN, p_max=pw.P_MAX)
    run = pw.run_mesh(G, law, 50)
    assert np.all(run.tx[0] == pw.P_MAX)  # Remark 5.1.4
    off = ~np.eye(4, dtype=bool)
    e = run.rss[-1][off].reshape(4, 3).mean(axis=1)
    assert np.allclose(e, 0.2, atol=1e-6)  # e_i → R_t
    assert np.nanmin(run.cir[-1]) >= pw.GAMMA_T
    assert np.nanmin(run.rss[-1]) >= pw.R_MIN


def test_shadowing_reciprocal_and_fading_stationary() -> None:
    rng = np.random.default_rng(1)
    s = pw.reciprocal_shadowing_db(50, 2.0, rng)
    assert np.array_equal(s, s.T) and np.all(np.diag(s) == 0)
    assert np.std(s[np.triu_indices(50, 1)]) == pytest.approx(2.0, rel=0.1)
    f = np.zeros((30, 30))
    for _ in range(200):
        f = pw.fading_step_db(f, 0.1, 0.5, 3.0, rng)
    assert np.array_equal(f, f.T)
    assert np.std(f[np.triu_indices(30, 1)]) == pytest.approx(3.0, rel=0.15)


def test_path_loss_rejects_zero_distance() -> None:
    with pytest.raises(ParameterError, match="d_m"):
        pw.path_loss_rss_dbm(-39, [1.0, 0.0], 2, 0.1)
    assert pw.path_loss_rss_dbm(-39, 1.0, 2, 0.1) == pytest.approx(-59.0)
