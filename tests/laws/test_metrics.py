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
