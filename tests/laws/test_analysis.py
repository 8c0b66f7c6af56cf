"""The bounds of docs/theory.md §11–14 against closed forms, the exact ODE, and the thesis' numbers."""

import math

import numpy as np
import pytest

from swarmlink.errors import ParameterError
from swarmlink.laws import analysis, forces
from swarmlink.laws.analysis import OBSTACLE_MARGIN, hex_spacing, obstacle_weight, suggest_params
from swarmlink.laws.contour import Contour


def test_damping_rules():
    # §4.5.1: m = 100, k_A1 = 0.0025, l(γ) of a=3, c=0.5, d=300
    l = Contour.appendix_i(3, 1, 0.5, 300).length
    assert analysis.damping_bound(100, 0.0025, l) == pytest.approx(2 * math.sqrt(100 * 0.0025 * l))
    assert analysis.thesis_damping(100, 0.0025, l) == pytest.approx(
        analysis.damping_bound(100, 0.0025, l) + 1
    )
    with pytest.raises(ParameterError, match="k_a=-1"):
        analysis.damping_bound(100, -1, l)


def test_x_swarm_ratio_and_check():
    assert analysis.x_swarm_ratio(34) == pytest.approx((34 / 33) ** (1 / 3) - 1)
    grid = np.array([0, 100, 200, 100j, 100 + 100j, 200 + 100j])
    assert analysis.is_x_swarm(grid, delta=90.0, Delta=10.0)  # Δ/δ = 0.11 > (6/5)^(1/3) − 1 = 0.063
    assert not analysis.is_x_swarm(grid, delta=98.0, Delta=5.0)  # spacing below δ + Δ
    assert not analysis.is_x_swarm(grid, delta=99.0, Delta=0.01)  # Δ/δ below the minimum


def test_overdamped_mode_exact_solution():
    mode = analysis.OverdampedMode(100.0, 64.3, 10.0, 800.0)
    assert mode.phi(0.0) == pytest.approx(800.0)
    # φ satisfies a1 φ̈ + a2 φ̇ + a3 φ = 0 (finite differences, h = 1e-3 s)
    t, h = 7.0, 1e-3
    d1 = (mode.phi(t + h) - mode.phi(t - h)) / (2 * h)
    d2 = (mode.phi(t + h) - 2 * mode.phi(t) + mode.phi(t - h)) / h**2
    assert 100 * d2 + 64.3 * d1 + 10 * mode.phi(t) == pytest.approx(0.0, abs=1e-4)
    assert (mode.phi(t + h) - mode.phi(t - h)) < 0  # decreasing


def test_thesis_bound_is_not_conservative_and_the_corrected_one_is():
    # the §4.5.1 centre-of-mass mode: thesis' λ1-bound < exact time ≤ corrected bound
    l = Contour.appendix_i(3, 1, 0.5, 300).length
    mode = analysis.OverdampedMode(
        100.0, analysis.thesis_damping(100, 0.0025, l), 0.0025 * l, 776.5
    )
    chk = analysis.lemma_4_3_4_check(mode, 1.0)
    assert chk["thesis_s"] < chk["exact_s"] <= chk["corrected_s"]
    assert (
        mode.phi(chk["thesis_s"]) > 1.0
    )  # at the thesis' time the centre is still off by more than ε_d


def test_free_fall_and_release_altitude():
    m, rho, A, C = 100.0, 1.814, 1.57, 0.4
    v_term = math.sqrt(2 * m * 9.81 / (rho * A * C))
    assert analysis.free_fall_speed(1000.0, m, rho, A, C) == pytest.approx(v_term)
    # early on it is a drag-free fall: ½ g t²
    assert analysis.free_fall_distance(0.1, m, rho, A, C) == pytest.approx(
        0.5 * 9.81 * 0.01, rel=1e-3
    )
    h = analysis.free_fall_distance(79.0, m, rho, A, C)
    assert analysis.free_fall_time(h, m, rho, A, C) == pytest.approx(79.0, rel=1e-9)
    # the thesis' 3167 m bound (§4.5.1) corresponds to t_m ≈ 79 s under 4.3.33
    assert analysis.release_altitude(79.2, m, rho, A, C) == pytest.approx(3167, rel=0.01)
    assert analysis.release_altitude_glider(79.0, 1.2) == pytest.approx(94.8)


def test_convergence_time_rejects_a_non_cohesive_swarm():
    with pytest.raises(ParameterError, match="no restoring force"):
        analysis.convergence_time(
            m=100,
            k_F=64,
            k_A1=0.0025,
            length=4000,
            k_M=6e6,
            n_units=34,
            delta=100,
            eps0_m=800,
            upsilon0_m=3000,
            r_c_m=450,
        )


def test_suggest_params_follows_remark_4_3_5():
    c = Contour.appendix_i(3, 1, 0.5, 300)
    s = analysis.suggest_params(c, 34, m=100)
    p = s.params
    assert p.k_A1 * c.length == pytest.approx(100 * 0.3**2)
    assert p.k_F == pytest.approx(analysis.thesis_damping(100, p.k_A1, c.length))
    assert s.delta_m + s.Delta_m == pytest.approx(s.d_m_m)
    assert s.Delta_m / s.delta_m > analysis.x_swarm_ratio(34)
    # the cap: the stage-1 cluster fits in the circle
    r_eq = analysis.stage1_cluster_radius(34, p.k_M, p.k_A1, c.length)
    assert r_eq <= analysis.STAGE1_FILL * s.r_c_m * (1 + 1e-9)
    with pytest.raises(ParameterError, match="n_units=1"):
        analysis.suggest_params(c, 1)


def test_automatic_k_o_outweighs_the_pushes_toward_an_obstacle_at_d0_from_its_edge():
    """k_O (4.4.6) by obstacle_weight: at d_0 outside the obstacle its field is OBSTACLE_MARGIN
    times what can push a unit in (the area's contour repulsion and one neighbour's k_M/a²)."""
    area = Contour.appendix_i(a=5, b=1, c=0.5, d=60)
    obstacle = Contour.appendix_i(a=4, c=0, d=50 / 3)  # a circle of radius 50 m at the centre
    plain = suggest_params(area, 12, d_0=10.0)
    assert plain.params.k_O == 0.0
    with_obstacle = suggest_params(area, 12, d_0=10.0, obstacles=[obstacle])
    p = with_obstacle.params
    assert (p.k_A1, p.k_R2, p.k_M) == (plain.params.k_A1, plain.params.k_R2, plain.params.k_M)
    a = hex_spacing(area.area, 12)
    ring = 60.0 * np.exp(1j * np.linspace(0, 2 * np.pi, 36, endpoint=False))  # 10 m out
    hold = np.abs(forces.obstacle(ring, obstacle, p.k_O))
    push = np.abs(forces.contour_repulsion(ring, area, p.k_R2, inside=np.ones(36))) + p.k_M / a**2
    # the weakest point of the ring still holds with the margin (1 % for the ring's sampling)
    assert (hold / push).min() == pytest.approx(OBSTACLE_MARGIN, rel=0.01)
    assert p.k_O == pytest.approx(obstacle_weight(area, [obstacle], p.k_R2, p.k_M, a, 10.0))


def test_a_c_shape_gets_a_stage_1_circle_that_holds_a_spreading_swarm():
    """Where the centroid is outside (a C shape), the largest inscribed circle of the guarded area
    (53 m here) would cap k_M so low that stage 2 never spreads 24 units; the circle grows about
    the pole until the cluster of the spreading k_M = 0.1 m ω² a³ fits (docs/theory.md §14)."""
    c = Contour.from_points([[-300, -300], [300, -300], [300, -150], [-150, -150], [-150, 150],
                             [300, 150], [300, 300], [-300, 300]], max_segment_m=5.0)
    steered = c.inset(35.0)
    s = suggest_params(c, 24, m=100, d_0=10.0, steered=steered, grow_circle=True)
    pole, r_in = steered.inscribed_circle
    assert s.circle[0] == pole and s.circle[1] > 2 * r_in
    a = hex_spacing(c.area, 24)
    assert s.params.k_M == pytest.approx(0.1 * 100 * 0.3**2 * a**3)
    r_eq = analysis.stage1_cluster_radius(24, s.params.k_M, s.params.k_A1, c.length)
    assert r_eq == pytest.approx(analysis.STAGE1_FILL * s.circle[1])
    assert suggest_params(c, 24, steered=steered).circle == steered.stage1_circle  # not asked to
    # the default field's circle holds 12 units under 0.73 of the spreading k_M: kept
    pent = Contour.appendix_i(a=5, b=1, c=0.5, d=60)
    kept = suggest_params(pent, 12, steered=pent.inset(35.0), grow_circle=True)
    assert kept.circle == pent.inset(35.0).stage1_circle
