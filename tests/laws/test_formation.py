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
