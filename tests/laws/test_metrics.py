"""Outcome scores on layouts whose answers are known."""

import math

import numpy as np
import pytest

from swarmlink.laws import metrics
from swarmlink.laws.contour import Contour

SQUARE = Contour([0j, 1000 + 0j, 1000 + 1000j, 1000j])


def hex_lattice(a: float) -> np.ndarray:
    pts = []
    for row in range(int(1000 / (a * math.sqrt(3) / 2)) + 1):
        y = row * a * math.sqrt(3) / 2
        for col in range(int(1000 / a) + 1):
            x = col * a + (a / 2 if row % 2 else 0)
            if x <= 1000 and y <= 1000:
                pts.append(complex(x, y))
    return np.array(pts)


def test_hex_lattice_scores_near_one():
    z = hex_lattice(50.0)
    assert metrics.inside_fraction(SQUARE, z) == 1.0
    assert metrics.min_separation(z) == pytest.approx(50.0)
    mean, cv = metrics.nn_stats(z)
    assert mean == pytest.approx(50.0) and cv == pytest.approx(0.0, abs=1e-9)
    # edges leave the lattice a little under-counted: N·(√3/2)a² ≈ A within the boundary rows
    assert metrics.hex_ratio(SQUARE, z) == pytest.approx(1.0, abs=0.05)
    assert metrics.coverage_fraction(SQUARE, z) > 0.97


def test_clustered_layout_scores_low():
    z = 500 + 500j + hex_lattice(50.0)[:100] * 0.1
    assert metrics.hex_ratio(SQUARE, z) < 0.2
    assert metrics.coverage_fraction(SQUARE, z) < 0.1


def test_inside_fraction_and_convergence_time():
    assert metrics.inside_fraction(SQUARE, np.array([1 + 1j, 2000 + 0j])) == 0.5
    t = np.arange(5.0)
    speed = np.array([[5, 5], [3, 1], [1, 1], [2.5, 0], [1, np.nan]])
    assert metrics.convergence_time(t, speed, 2.0) == 4.0
    assert math.isnan(metrics.convergence_time(t, np.full((5, 2), 3.0), 2.0))
    with pytest.raises(ValueError, match="not finite"):
        metrics.min_separation(np.array([0j, np.nan]))


def test_lloyd_puts_four_units_at_the_centres_of_a_squares_quadrants():
    """The known optimum of the mean distance for 4 points in a square: its quadrants' centres."""
    g = metrics.area_samples(SQUARE, grid=100)
    z = metrics.lloyd(g, 4, np.random.default_rng(0))
    expected = np.array([250 + 250j, 750 + 250j, 250 + 750j, 750 + 750j])
    # within 2 % of the side: the lattice of samples (10 m) and the stopping tolerance
    assert all(np.min(np.abs(expected - p)) < 20.0 for p in z), z
    assert metrics.cvt_ratio(g, z, z) == 1.0


def test_lloyd_keeps_every_unit_inside_a_c_shape_whose_centroid_is_outside():
    c_shape = Contour([0j, 600 + 0j, 600 + 150j, 150 + 150j, 150 + 450j, 600 + 450j, 600 + 600j,
                       600j])
    assert c_shape.winding_number([c_shape.centroid])[0] == 0  # the centroid lies outside
    g = metrics.area_samples(c_shape, grid=100)
    z = metrics.lloyd(g, 12, np.random.default_rng(1))
    assert c_shape.winding_number(z).all()
    # a clump at one tip covers the arms badly: more than 1.3 times the reference's mean distance
    clump = 40 + 40j + 10 * np.arange(12)
    assert metrics.cvt_ratio(g, clump, z) > 1.3
    rng = np.random.default_rng(2)
    random_drop = g[rng.choice(g.size, 12, replace=False)]
    assert metrics.cvt_ratio(g, random_drop, z) > 1.0  # the reference is better than chance


def test_area_samples_leave_out_the_holes():
    hole = Contour([400 + 400j, 600 + 400j, 600 + 600j, 400 + 600j])
    g = metrics.area_samples(SQUARE, grid=50, holes=(hole,))
    assert not hole.winding_number(g).any()
    assert g.size == pytest.approx(50 * 50 * (1 - 0.04), rel=0.05)  # the hole is 4 % of the area
