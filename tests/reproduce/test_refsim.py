"""The point-mass reference simulator (the thesis' chapter 3–4 world) against the thesis' claims."""

import dataclasses

import numpy as np
import pytest

from swarmlink.errors import ParameterError
from swarmlink.laws import metrics
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import (
    FormationParams,
)
from swarmlink.reproduce import ch3, ch4, ch4_flight
from swarmlink.reproduce.refsim import FreeFall, Glide, PeerTable, Realism, RefSimConfig, simulate

CIRCLE = Contour.appendix_i(2, 1, 0.0, 100)  # radius 100 m about 0
P = FormationParams(k_A1=0.01, k_A2=0.01, k_R2=1e3, k_M=1e4, k_F=20.0, m=1.0)


def test_peer_table_ages_out():
    t = PeerTable(3, age_limit_s=2.0)
    t.hear(
        np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], bool), np.array([1 + 0j, 2 + 0j, 3 + 0j]), 10.0
    )
    z, mask = t.view(11.0)
    assert mask.tolist() == [[False, True, False], [True, False, False], [False, False, False]]
    assert z[0, 1] == 2
    assert not t.view(12.5)[1].any()


def test_prop_3_2_2_centre_of_mass_moves_straight_to_z_c():
    cfg = ch3.x_swarm_run()
    res = simulate(cfg)
    c = cfg.areas[0].contour
    n_in = np.array([c.winding_number(z).sum() for z in res.z])
    outside = np.flatnonzero(n_in == 0)
    zcm = res.z[outside].mean(axis=1)
    start, goal = zcm[0], c.centroid
    direction = (goal - start) / abs(goal - start)
    off_line = np.abs(np.imag((zcm - start) * np.conj(direction)))
    assert outside.size > 10
    assert off_line.max() < 0.01 * abs(goal - start)
    # and it moves towards z_c: |ε| decreases monotonically while all are outside
    assert np.all(np.diff(np.abs(zcm - goal)) <= 1e-9)


@pytest.mark.parametrize("a", [4, 6])
def test_prop_3_2_6_single_unit_settles_where_symmetry_axes_cross(a):
    cfg = ch3.symmetric_single(a)
    res = simulate(cfg)
    assert abs(res.z[-1, 0] - cfg.areas[0].contour.centroid) < 0.01 * 60  # 1 % of d


def test_chapter_3_four_units_inside_and_still_within_600_steps():
    res = simulate(ch3.four_units())
    assert res.t_s.size == 601
    assert metrics.inside_fraction(ch3.shape_3_3(), res.z[-1]) == 1.0
    assert ch3.settle_step(res) <= 600
    assert np.nanmax(res.speed[-1]) < 0.01 * np.nanmax(res.speed)


@pytest.mark.parametrize("realistic", [False, True])
def test_sec_4_5_1_all_inside_at_touchdown_from_4500_m(realistic):
    cfg = ch4.single_target(realistic)
    res = simulate(cfg)
    shape = cfg.areas[0].contour
    assert len(res.touchdowns) == 34
    assert metrics.inside_fraction(shape, res.final_z) == 1.0
    (sw,) = res.switches
    bound = ch4.bound_for(cfg)
    h_corr = ch4.FALL.fallen_m(bound.corrected_s)
    # the switch happens high enough: travel to the switch is below the corrected release bound
    assert 0 < sw.travel_m < h_corr
    assert sw.alt_m == pytest.approx(4500 - sw.travel_m)
    if realistic:  # noise, drag and 2 g delay the switch (thesis: 757 m → 1584 m)
        ideal = simulate(ch4.single_target(False)).switches[0].travel_m
        assert sw.travel_m > ideal


def test_sec_4_5_4_shape_change_reforms_inside():
    cfg = ch4_flight.shape_transition()
    res = simulate(cfg)
    tri = cfg.events[0].contour
    assert metrics.inside_fraction(tri, res.final_z) == 1.0
    before = np.searchsorted(res.t_s, 149.0)
    assert (
        metrics.inside_fraction(cfg.areas[0].contour, res.z[before]) == 1.0
    )  # was in the heptagon


@pytest.mark.parametrize("kind,n_final", [("add", 26), ("remove", 14)])
def test_sec_4_5_5_redistributes_with_every_unit_inside(kind, n_final):
    cfg = ch4_flight.add_remove(kind)
    res = simulate(cfg)
    fz = res.final_z[~np.isnan(res.final_z)]
    assert fz.size == n_final
    assert metrics.inside_fraction(cfg.areas[0].contour, fz) == 1.0


@pytest.mark.parametrize("case", ["a", "b"])
def test_sec_4_4_3_no_unit_ever_inside_an_obstacle(case):
    cfg, obstacles, target = ch4_flight.obstacle_case(case)
    res = simulate(dataclasses.replace(cfg, record_every=1))
    assert ch4_flight.entered_obstacle(res, obstacles) == 0
    assert metrics.inside_fraction(target, res.z[-1]) == 1.0


def test_refsim_is_seeded_and_bad_config_is_named():
    base = ch4.single_target(True)
    short = dataclasses.replace(base, release_alt_m=600.0)
    a, b = simulate(short), simulate(short)
    assert np.array_equal(a.final_z, b.final_z)
    c = simulate(dataclasses.replace(short, seed=99))
    assert not np.array_equal(a.final_z, c.final_z)  # GPS noise is drawn from the seed
    with pytest.raises(ParameterError, match="N = 0"):
        RefSimConfig(base.areas, np.array([], complex), np.array([], int))
    with pytest.raises(ParameterError, match=r"z0\[1\] is not finite"):
        RefSimConfig(base.areas, np.array([0j, np.nan]), np.zeros(2, int))
    with pytest.raises(ParameterError, match="packet_loss"):
        Realism(packet_loss=1.5)
    with pytest.raises(ParameterError, match="both release_alt_m and vertical"):
        RefSimConfig(base.areas, np.array([0j]), np.zeros(1, int), release_alt_m=100.0)


def test_packet_loss_still_lands_inside():
    cfg = dataclasses.replace(
        ch4.single_target(False), realism=Realism(packet_loss=0.3, peer_age_limit_s=2.0)
    )
    res = simulate(cfg)
    assert metrics.inside_fraction(cfg.areas[0].contour, res.final_z) == 1.0
    assert res.switches  # the switch spreads even when some broadcasts are lost


def test_vertical_free_fall_matches_4_3_33():
    cfg = ch4.single_target(False)
    res = simulate(cfg)
    t_land = res.touchdowns[0].t_s
    from swarmlink.laws import analysis

    t_exact = analysis.free_fall_time(
        4500.0, FreeFall().m, FreeFall().rho, FreeFall().A_r, FreeFall().C_d
    )
    assert abs(t_land - t_exact) <= cfg.dt_s  # touchdown is detected within one step


def test_glide_descends_at_its_sink_rate():
    """The refsim's constant-sink vertical model: every unit lands at h / w (within one step)."""
    cfg = dataclasses.replace(ch4.single_target(False), vertical=Glide(15.0))
    res = simulate(cfg)
    assert len(res.touchdowns) == 34
    t_exact = cfg.release_alt_m / 15.0
    assert all(abs(td.t_s - t_exact) <= cfg.dt_s for td in res.touchdowns)
