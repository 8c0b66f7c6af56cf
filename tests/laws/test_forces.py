"""Every force (docs/theory.md §6), vectorised, against a brute-force double loop over units and
contour points."""

import math

import numpy as np
import pytest

from swarmlink.laws import forces
from swarmlink.laws.contour import Contour

RTOL = 1e-9  # both sides compute the same sums in float64; 1e-9 leaves room for summation order


@pytest.fixture(scope="module")
def shape() -> Contour:
    return Contour.appendix_i(5, 1, 0.7, 60, K=1000)


@pytest.fixture(scope="module")
def z() -> np.ndarray:
    rng = np.random.default_rng(7)
    return (rng.uniform(-400, 400, 60) + 1j * rng.uniform(-400, 400, 60)).astype(complex)


def close(a, b):
    """Per-unit relative error against the largest force in the set (a force near 0 is compared
    to the field's scale, not to itself)."""
    scale = np.max(np.abs(b))
    assert np.all(np.abs(a - b) <= RTOL * scale), np.max(np.abs(a - b)) / scale


def loop_kernel(zi, contour, power, eps):
    total = 0j
    for zk, w in zip(contour.z, contour.weights, strict=True):
        d = zi - zk
        total += w * d / (abs(d) ** 2 + eps**2) ** (power / 2)
    return total


def test_attraction_and_repulsion_match_the_loop(shape, z):
    n = shape.winding_number(z)
    assert 0 < n.sum() < z.size  # some inside, some outside
    eps = shape.mean_segment_m
    fa = forces.attraction(z, shape, 0.004)
    fr = forces.contour_repulsion(z, shape, 4000.0)
    loop_a = np.array(
        [
            0.004
            * (1 - ni)
            * sum(w * (zk - zi) for zk, w in zip(shape.z, shape.weights, strict=True))
            for zi, ni in zip(z, n, strict=True)
        ]
    )
    loop_r = np.array(
        [4000.0 * ni * loop_kernel(zi, shape, 3, eps) for zi, ni in zip(z, n, strict=True)]
    )
    close(fa, loop_a)
    close(fr, loop_r)
    assert np.all(fa[n == 1] == 0) and np.all(fr[n == 0] == 0)


def test_anti_chattering_and_obstacle_match_the_loop(shape, z):
    n = shape.winding_number(z)
    eps = shape.mean_segment_m
    f = forces.anti_chattering_attraction(z, shape, 0.01, 50.0)
    loop = np.array(
        [
            (1 - ni)
            * (0.01 * shape.length * (shape.centroid - zi) - 50.0 * loop_kernel(zi, shape, 3, eps))
            for zi, ni in zip(z, n, strict=True)
        ]
    )
    close(f, loop)
    obs = Contour.appendix_i(3, 1, 0.0, 30, K=400, center=500 + 500j)
    fo = forces.obstacle(z, obs, 1e6)
    close(fo, np.array([1e6 * loop_kernel(zi, obs, 4, obs.mean_segment_m) for zi in z]))
    # the obstacle pushes away: the force points from the obstacle towards the unit
    assert np.all(np.real(np.conj(fo) * (z - obs.centroid)) > 0)


def loop_inter_member(z, k_m, d_0=0.0, d_c=math.inf):
    out = np.zeros(z.size, complex)
    for i in range(z.size):
        for j in range(z.size):
            if i == j:
                continue
            d = z[i] - z[j]
            r = abs(d)
            if r < d_c:
                out[i] += k_m * d / (r * max(r - d_0, forces.GAP_MIN_M) ** 2)
    return out


@pytest.mark.parametrize("d_0,d_c", [(0.0, math.inf), (2.0, math.inf), (2.0, 150.0)])
def test_inter_member_matches_the_loop(z, d_0, d_c):
    close(forces.inter_member(z, 6e4, d_0, d_c), loop_inter_member(z, 6e4, d_0, d_c))


def test_point_law_is_3_1_10(z):
    # d_0 = 0: k_m Σ (z_i − z_j)/|z_i − z_j|³ exactly
    ref = np.array(
        [
            6e4 * sum((z[i] - z[j]) / abs(z[i] - z[j]) ** 3 for j in range(z.size) if j != i)
            for i in range(z.size)
        ]
    )
    close(forces.inter_member(z, 6e4), ref)


def test_kdtree_path_equals_dense_path():
    rng = np.random.default_rng(3)
    n = forces.KDTREE_MIN_N + 50
    z = rng.uniform(0, 3000, n) + 1j * rng.uniform(0, 3000, n)
    z[5] = z[6]  # a coincident pair on the tree path too
    tree = forces.inter_member(z, 5e5, 2.0, 120.0)
    d = z[:, None] - z[None, :]
    r = np.abs(d)
    mask = (r < 120.0) & ~np.eye(n, dtype=bool) & (r > 0)
    gap = np.maximum(r - 2.0, forces.GAP_MIN_M)
    dense = 5e5 * np.sum(np.where(mask, d / (np.where(r > 0, r, 1) * gap**2), 0), axis=1)
    coincident = 5e5 / forces.GAP_MIN_M**2  # the pair's own push, ±x
    dense[5] += coincident
    dense[6] -= coincident
    close(tree, dense)


def test_known_view_equals_full_knowledge_when_everything_is_known(z):
    n = z.size
    full = forces.inter_member(z, 6e4, 1.0)
    view = forces.inter_member(z, 6e4, 1.0, known=np.broadcast_to(z, (n, n)).copy())
    close(view, full)
    mask = np.ones((n, n), bool)
    mask[0, 1:] = False  # unit 0 hears nobody
    part = forces.inter_member(
        z, 6e4, 1.0, known=np.broadcast_to(z, (n, n)).copy(), known_mask=mask
    )
    assert part[0] == 0  # unit 0 feels nobody it has not heard
    close(part[1:], full[1:])  # the others still hear everyone


def test_regularised_forces_are_finite(shape):
    z = np.array([0j, 0j, 0j, 1e-9 + 0j, shape.z[10], shape.z[10] + 1e-12])
    fm = forces.inter_member(z, 6e4, 2.0)
    assert np.all(np.isfinite(fm))
    assert fm[0].real > 0 and fm[2].real < 0  # coincident: lower index pushed +x, higher −x
    assert abs(np.sum(fm)) < 1e-6 * np.max(np.abs(fm))  # Newton's third law holds pairwise
    for f in (
        forces.contour_repulsion(z, shape, 4000.0),
        forces.anti_chattering_attraction(z, shape, 0.01, 1e3),
        forces.obstacle(z, shape, 1e6),
    ):
        assert np.all(np.isfinite(f))


def test_damping_saturation_drag():
    v = np.array([3 + 4j, 0j, -10 + 0j])
    assert np.array_equal(forces.damping(v, 9.0), 9.0 * v)
    u = forces.saturate(np.array([300 + 400j, 1 + 0j, 0j]), 100.0)
    assert abs(u[0]) == pytest.approx(100.0) and np.angle(u[0]) == pytest.approx(
        np.angle(300 + 400j)
    )
    assert u[1] == 1 and u[2] == 0
    drag = forces.horizontal_drag(v, 1.814, 0.53, 0.1)
    assert drag[0] == pytest.approx(-0.5 * 1.814 * 0.53 * 0.1 * 5 * (3 + 4j))  # ½ρAC|v|² against v
    assert drag[1] == 0


@pytest.mark.parametrize(
    "call,match",
    [
        (
            lambda: forces.attraction(np.array([np.nan + 0j]), Contour.appendix_i(3, 1, 0, 1), 1.0),
            r"z\[0\] is not finite",
        ),
        (lambda: forces.inter_member(np.array([0j, 1j]), -1.0), "k_m=-1.0"),
        (lambda: forces.inter_member(np.array([0j, 1j]), 1.0, d_0=-2), "d_0=-2"),
        (lambda: forces.damping(np.array([0j]), float("nan")), "k_f=nan"),
        (lambda: forces.saturate(np.array([1j]), 0.0), "F_max=0.0"),
    ],
)
def test_bad_input_names_the_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_no_units_give_no_forces() -> None:
    """An empty swarm (every unit landed or lost) is a valid input: empty in, empty out."""
    c = Contour.appendix_i(5, 1, 0.7, 60, K=200)
    none = np.zeros(0, complex)
    for f in (forces.inter_member(none, 1e4), forces.inter_member(none, 1e4, known=np.zeros((0, 0))),
              forces.contour_repulsion(none, c, 1e3), forces.attraction(none, c, 1e-3)):
        assert f.shape == (0,) and f.dtype == np.complex128


C_SHAPE = Contour.from_points(
    [[-300, -300], [300, -300], [300, -150], [-150, -150], [-150, 150], [300, 150],
     [300, 300], [-300, 300]], max_segment_m=5.0,
)  # fmt: skip


def test_nearest_point_attraction_is_3_1_8_on_a_circle():
    circle = Contour.appendix_i(4, c=0, d=50, K=2000)
    z = np.array([300 + 0j, -200 + 400j, 10 - 160j])
    thesis = forces.attraction(z, circle, 2.0)
    nearest = forces.nearest_point_attraction(z, circle, 2.0)
    # a K-gon's nearest point (the foot on an edge) lies off the ray to z_c by up to π/K = 1.6e-3 rad
    np.testing.assert_allclose(nearest, thesis, rtol=2e-3)


def test_a_c_shape_pulls_a_unit_in_the_mouth_into_the_nearest_arm():
    assert not C_SHAPE.centroid_well_inside and not C_SHAPE.winding_number([C_SHAPE.centroid])[0]
    # in the mouth: above the south arm, below the north one, and at the centroid (130 m from the spine)
    z = np.array([150 - 140j, 150 + 140j, C_SHAPE.centroid])
    f = forces.attraction(z, C_SHAPE, 1.0, C_SHAPE.winding_number(z))
    assert f[0].imag < 0 and abs(f[0].real) < 1e-6 * abs(f[0])  # south, into the south arm
    assert f[1].imag > 0 and abs(f[1].real) < 1e-6 * abs(f[1])  # north, into the north arm
    assert f[2].real < 0  # from the centroid (outside): west, into the spine
    # the thesis' law would hold the centroid unit where it is, and pull the others to it
    assert forces.stage1_attraction(z[2:], C_SHAPE, 1.0, C_SHAPE.centroid)[0] == 0


def test_a_unit_outside_a_c_shape_reaches_it_under_the_stage_2_attraction():
    z, v = np.array([150 + 0j, 600 + 50j, -700 - 500j]), np.zeros(3, complex)
    for _ in range(4000):  # m = 1, k_f = 3: critically damped enough to settle within 40 s
        n = C_SHAPE.winding_number(z)
        u = forces.attraction(z, C_SHAPE, 1e-3, n) - forces.damping(v, 3.0)
        v = v + u * 0.01
        z = z + v * 0.01
    assert C_SHAPE.winding_number(z).all()
