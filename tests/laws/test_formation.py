"""The two-stage controller's state machine and the thesis' propositions in the point-mass world."""


import numpy as np
import pytest

from swarmlink.errors import ParameterError
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import (
    Area,
    Formation,
    FormationParams,
    Stage,
    SwitchRule,
    check_step,
)

CIRCLE = Contour.appendix_i(2, 1, 0.0, 100)  # radius 100 m about 0
P = FormationParams(k_A1=0.01, k_A2=0.01, k_R2=1e3, k_M=1e4, k_F=20.0, m=1.0)


def test_params_are_validated_by_name():
    with pytest.raises(ParameterError, match="k_M=-1"):
        P.with_(k_M=-1)
    with pytest.raises(ParameterError, match="m=0"):
        P.with_(m=0)
    with pytest.raises(ParameterError, match=r"d_0=5.* below d_c=5"):
        P.with_(d_0=5, d_c=5)
    with pytest.raises(ParameterError, match="N = 0"):
        Formation([Area(CIRCLE, P)], np.array([], int))
    with pytest.raises(ParameterError, match=r"dt_s=1\.0 is too coarse"):
        check_step(P, 1.0)
    with pytest.raises(ValueError, match=r"z\[1\] is not finite"):
        Formation.single(CIRCLE, P, 2).control(np.array([0j, np.nan]), np.zeros(2))


def test_stage_latch_is_swarm_wide_and_never_goes_back():
    f = Formation.single(CIRCLE, P, 3)
    z_out = np.array([500 + 0j, 10 + 0j, -10 + 0j])
    f.control(z_out, np.zeros(3))
    assert np.all(f.stage == Stage.COHESIVE)  # one unit outside r_c keeps everybody in stage 1
    z_in = np.array([20 + 0j, 10 + 0j, -10 + 0j])
    f.control(z_in, np.zeros(3))
    assert np.all(f.stage == Stage.FORMATION)
    f.control(z_out, np.zeros(3))
    assert np.all(f.stage == Stage.FORMATION)  # Remark 4.2.1


def test_partial_knowledge_switch_rule():
    f = Formation.single(CIRCLE, P, 3)
    z = np.array([20 + 0j, 10 + 0j, 500 + 0j])  # unit 2 is still far out
    known = np.broadcast_to(z, (3, 3)).copy()
    mask = np.ones((3, 3), bool)
    mask[0, 2] = False  # unit 0 has not heard unit 2
    f.control(z, np.zeros(3), known=known, known_mask=mask)
    assert f.stage.tolist() == [Stage.COHESIVE] * 3  # unit 0 knows only 2 of 3 < quorum 1.0
    f2 = Formation.single(CIRCLE, P, 3, switch_quorum=0.6)
    f2.control(z, np.zeros(3), known=known, known_mask=mask)
    assert f2.stage.tolist() == [Stage.FORMATION, Stage.COHESIVE, Stage.COHESIVE]
    f2.control(z, np.zeros(3), known=known, known_mask=mask)
    # unit 0's switch travels with its position: units 1 and 2 hear it and follow
    assert f2.stage.tolist() == [Stage.FORMATION] * 3


def test_freeze_stops_the_formation_forces():
    f = Formation.single(CIRCLE, P.with_(two_stage=False), 2, freeze_alt_m=500.0)
    z, v = np.array([20 + 0j, -30 + 5j]), np.array([1 + 1j, 0j])
    u = f.control(z, v, alt_m=np.array([900.0, 800.0]))
    assert np.abs(u + P.k_F * v).max() > 1.0  # formation forces act
    u = f.control(z, v, alt_m=np.array([900.0, 499.0]))
    assert f.frozen and np.all(f.stage == Stage.FROZEN)
    assert np.allclose(u, -P.k_F * v)  # damping only: relative positions freeze


def test_added_units_join_the_current_stage_and_lost_units_feel_nothing():
    f = Formation.single(CIRCLE, P.with_(two_stage=False), 2)
    ids = f.add_units(0, 2)
    assert ids.tolist() == [2, 3] and np.all(f.stage == Stage.FORMATION)
    f.remove_units([1])
    u = f.control(np.array([10 + 0j, 20 + 0j, -20 + 0j, 40j]), np.zeros(4))
    assert u[1] == 0 and np.all(u[[0, 2, 3]] != 0)


def test_held_peers_at_their_last_known_points_still_make_the_quorum():
    """An agent passes the peers it holds (silent, at their last known points): a flickering peer
    still counts towards the quorum, judged where it was last heard (docs/theory.md §9.1)."""
    f = Formation.single(CIRCLE, P, 4, switch_quorum=0.75)
    z = np.array([10 + 0j, 400 + 0j, 400j, -600 + 0j])  # where the units really are now
    known = np.broadcast_to(np.array([10 + 0j, 30 + 0j, 30j, 0j]), (4, 4)).copy()
    mask = np.zeros((4, 4), bool)
    mask[0, :3] = True  # unit 0 holds units 1 and 2 where it last heard them; 3 it never heard
    f.update_stage(z, known=known, known_mask=mask, rows=np.array([0]))
    assert f.stage.tolist() == [Stage.FORMATION] + [Stage.COHESIVE] * 3
    assert f.switched_by == {0: SwitchRule.EVIDENCE}
    lone = Formation.single(CIRCLE, P, 4, switch_quorum=0.75)
    only_one = mask.copy()
    only_one[0, 2] = False  # without the held unit 2 it knows 2 of 4 < 0.75 × 4
    lone.update_stage(z, known=known, known_mask=only_one, rows=np.array([0]))
    assert lone.stage[0] == Stage.COHESIVE


def test_the_fallback_switch_is_off_unless_asked_and_fires_at_switch_by_s():
    z = np.array([500 + 0j, 10 + 0j])  # unit 0 far out: the thesis' rule never switches
    thesis = Formation.single(CIRCLE, P, 2)
    assert thesis.switch_by_s == float("inf")  # the reproductions keep the thesis' rule
    thesis.update_stage(z, t_s=1e6)
    assert np.all(thesis.stage == Stage.COHESIVE)
    f = Formation.single(CIRCLE, P, 2, switch_by_s=60.0)
    f.update_stage(z, t_s=59.9)
    assert np.all(f.stage == Stage.COHESIVE)
    f.update_stage(z, t_s=60.0)
    assert np.all(f.stage == Stage.FORMATION) and f.switched_by == {0: "fallback", 1: "fallback"}
    # per unit on what it knows: the fallback for unit 0, and unit 1 follows it by rule 2
    g = Formation.single(CIRCLE, P, 2, switch_by_s=60.0)
    known, mask = np.broadcast_to(z, (2, 2)).copy(), np.ones((2, 2), bool)
    g.update_stage(z, known=known, known_mask=mask, rows=np.array([0]), t_s=60.0)
    g.update_stage(z, known=known, known_mask=mask, rows=np.array([1]), t_s=10.0)
    assert g.switched_by == {0: SwitchRule.FALLBACK, 1: SwitchRule.HEARD}
    with pytest.raises(ParameterError, match="switch_by_s=nan"):
        Formation.single(CIRCLE, P, 2, switch_by_s=float("nan"))


def _swarm_views(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random swarm about CIRCLE (some units outside, two coincident) and who hears whom."""
    z = rng.normal(0, 80, n) + 1j * rng.normal(0, 80, n)
    z[3] = z[2]  # coincident: the deterministic push apart
    v = rng.normal(0, 3, n) + 1j * rng.normal(0, 3, n)
    heard = rng.random((n, n)) < 0.7
    return z, v, heard


@pytest.mark.parametrize("stage", [Stage.COHESIVE, Stage.FORMATION, "mixed"])
def test_a_units_own_row_is_the_swarm_wide_laws_row(stage):
    """unit_control on one unit's view is control's row for that unit (known[i] = its view):
    F_M with a range limit and d_0, both stages and the two at once (the swarm-wide call masks
    them, one unit's call does not), an obstacle and the saturation."""
    rng = np.random.default_rng(7)
    n = 9
    obstacle = Contour.appendix_i(2, 1, 0.0, 15, K=200, center=40 + 40j)
    p = P.with_(d_0=5.0, d_c=150.0, k_AC=50.0, k_O=1e5, F_max=80.0)
    for trial in range(5):
        z, v, heard = _swarm_views(rng, n)
        f = Formation([Area(CIRCLE, p)], np.zeros(n, int), obstacles=[obstacle])
        f.stage[:] = np.arange(n) % 2 + Stage.COHESIVE if stage == "mixed" else stage
        f.remove_units([n - 1])
        whole = f.control(z, v, known=np.broadcast_to(z, (n, n)).copy(), known_mask=heard,
                          update=False)
        for i in range(n):
            own = f.unit_control(i, z, v[i], heard[i])
            assert own == pytest.approx(whole[i], rel=1e-12, abs=1e-12), (trial, i)
        assert whole[n - 1] == 0 and f.unit_control(n - 1, z, v[n - 1], heard[n - 1]) == 0


def test_a_units_own_stage_latch_is_the_swarm_wide_rule_for_it():
    rng = np.random.default_rng(3)
    n = 8
    for trial in range(20):
        z = rng.normal(0, 60, n) + 1j * rng.normal(0, 60, n)
        alt = rng.uniform(50, 400, n)
        known = rng.random(n) < 0.8
        stages = rng.choice([Stage.COHESIVE, Stage.FORMATION], n, p=[0.8, 0.2])
        kw = dict(switch_quorum=0.7, switch_by_s=100.0, freeze_alt_m=60.0)
        whole, own = Formation.single(CIRCLE, P, n, **kw), Formation.single(CIRCLE, P, n, **kw)
        whole.stage[:] = own.stage[:] = stages
        t = float(rng.uniform(0, 150))
        whole.update_stage(z, alt, np.broadcast_to(z, (n, n)).copy(),
                           np.broadcast_to(known, (n, n)).copy(), [0], t)
        own.unit_update_stage(0, z, alt, known, t)
        assert own.stage.tolist() == whole.stage.tolist(), trial
        assert own.switched_by == whole.switched_by and own.frozen == whole.frozen


#: a C (docs/theory.md §6): its centroid lies in the gap, outside, so F̃_A2 aims at the nearest point
C_SHAPE = Contour.from_points(
    [[-300, -300], [300, -300], [300, -150], [-150, -150], [-150, 150], [300, 150],
     [300, 300], [-300, 300]], max_segment_m=5.0,
)  # fmt: skip


def _stage2_summed(contour: Contour, z: np.ndarray, p: FormationParams) -> list[complex]:
    """F̃_A2 + F_R2 from the two force laws, as the general path sums them."""
    from swarmlink.laws import forces

    n = contour.winding_number(z)
    return (forces.anti_chattering_attraction(z, contour, p.k_A2, p.k_AC, n)
            + forces.contour_repulsion(z, contour, p.k_R2, n)).tolist()


@pytest.mark.parametrize("where", ["inside", "outside", "both"])
def test_stage2_forces_are_the_two_laws_summed_bit_for_bit(where: str):
    """Units all inside γ skip F̃_A2's zero terms; the value is the same sum of 4.4.5 and 4.2.13,
    bit for bit, and with k_R2 = 0 the general sum is taken."""
    rng = np.random.default_rng(7)
    r = {"inside": (0, 90), "outside": (110, 300), "both": (0, 300)}[where]
    for p in (P, P.with_(k_R2=0.0), P.with_(k_AC=5.0)):
        area = Area(CIRCLE, p)
        z = rng.uniform(*r, 9) * np.exp(2j * np.pi * rng.random(9))
        assert Formation._stage2_forces(area, z).tolist() == _stage2_summed(CIRCLE, z, p), (where, p)
        for k in range(z.size):  # one agent's own row, as unit_control asks
            one = z[k : k + 1]
            assert Formation._stage2_forces(area, one).tolist() == _stage2_summed(CIRCLE, one, p), (
                where, p, k)


def test_stage2_forces_in_a_non_convex_area_are_the_two_laws_summed_bit_for_bit():
    """In a C, with its centroid outside: a unit in an arm (inside), one in the gap and one
    beyond the back (outside), each alone and all three as a row."""
    z = np.array([-225 + 0j, 100 + 0j, -400 + 0j])
    assert C_SHAPE.winding_number(z).tolist() == [1, 0, 0]
    for p in (P, P.with_(k_AC=5.0)):
        area = Area(C_SHAPE, p)
        assert Formation._stage2_forces(area, z).tolist() == _stage2_summed(C_SHAPE, z, p)
        for k in range(z.size):
            one = z[k : k + 1]
            assert Formation._stage2_forces(area, one).tolist() == _stage2_summed(C_SHAPE, one, p)
