"""Contour geometry against closed forms and an independent point-in-polygon test."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmlink.errors import ContourError
from swarmlink.laws.contour import Contour
from swarmlink.laws.geo import LocalFrame

K = 1000
R = 150.0  # circle radius, m


@pytest.fixture(scope="module")
def circle() -> Contour:
    # Appendix I with a − b = 1, c = 0 is a circle of radius d, centred at 0
    return Contour.appendix_i(2, 1, 0.0, R, K=K, center=30 - 40j)


def test_circle_closed_forms(circle):
    # the inscribed polygon's perimeter is 2πR·sin(π/K)/(π/K): 1.6e-6 relative at K = 1000
    assert circle.length == pytest.approx(2 * math.pi * R, rel=1e-3)
    assert abs(circle.centroid - (30 - 40j)) < 1e-3 * R
    assert circle.r_c == pytest.approx(R, rel=1e-3)
    assert circle.area == pytest.approx(math.pi * R**2, rel=1e-3)
    centre, radius = circle.inscribed_circle
    assert abs(centre - (30 - 40j)) < 1e-3 * R and radius == pytest.approx(R, rel=1e-3)
    assert circle.dz_abs.sum() == pytest.approx(circle.length)
    assert circle.weights.sum() == pytest.approx(circle.length)


def test_circle_winding_number(circle):
    z = np.array(
        [30 - 40j, 30 - 40j + 0.99 * R, 30 - 40j + 1.01 * R, 1e6 + 0j, 30 - 40j - 0.5j * R]
    )
    assert circle.winding_number(z).tolist() == [1, 1, 0, 0, 1]


def test_boundary_points_are_consistently_inside(circle):
    on = circle.z[::37]
    # exactly on the vertices, on edge midpoints and a hair outside: same answer every time, no NaN
    mids = 0.5 * (circle.z + np.roll(circle.z, -1))[::41]
    nudged = on + (on - circle.centroid) / np.abs(on - circle.centroid) * 1e-12 * R
    for pts in (on, mids, nudged):
        n1 = circle.winding_number(pts)
        n2 = circle.winding_number(pts.copy())
        assert n1.dtype == np.int8 and np.array_equal(n1, n2)
        assert np.all(n1 == 1)
    assert circle.winding_number(np.array([np.nan + 0j]))[0] == 0


def test_appendix_i_shapes_have_the_thesis_symmetry():
    pent = Contour.appendix_i(5, 1, 0.7, 60)
    assert abs(pent.centroid) < 1e-9 * 60  # symmetric about the origin
    assert pent.r_c > 0 and pent.stage1_circle == (pent.centroid, pent.r_c)


def _cauchy_winding(z: complex, poly: np.ndarray) -> float:
    """Independent reference: (1/2π) Σ arg((z_{k+1} − z)/(z_k − z)), the discrete 2.3.13."""
    a = poly - z
    b = np.roll(poly, -1) - z
    return float(np.sum(np.angle(b / a)) / (2 * math.pi))


@st.composite
def star_polygons(draw):
    """Random simple polygons: star-shaped about 0 (angles jittered about n equal steps, so every
    gap is below π) with radii in [0.3, 1] × scale."""
    n = draw(st.integers(3, 40))
    jitter = np.array(draw(st.lists(st.floats(-0.45, 0.45), min_size=n, max_size=n)))
    angles = (np.arange(n) + jitter) * 2 * math.pi / n
    radii = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    scale = draw(st.floats(1.0, 1e4))
    return scale * radii * np.exp(1j * angles)


@settings(max_examples=60, deadline=None)
@given(
    poly=star_polygons(),
    probe=st.lists(st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2)), min_size=1, max_size=30),
)
def test_winding_number_agrees_with_cauchy_sum(poly, probe):
    c = Contour(poly)
    scale = np.max(np.abs(poly))
    z = np.array([complex(x, y) for x, y in probe]) * scale
    n = c.winding_number(z)
    d = c.distance_to_boundary(z)
    for zi, ni, di in zip(z, n, d, strict=True):
        if di > 1e-6 * scale:  # away from the measure-zero boundary the two must agree exactly
            assert ni == round(abs(_cauchy_winding(zi, c.z)))


@settings(max_examples=40, deadline=None)
@given(poly=star_polygons(), t=st.floats(0, 1), k=st.integers(0, 10**6))
def test_no_nan_and_inside_on_the_boundary(poly, t, k):
    c = Contour(poly)
    i = k % len(c)
    on = c.z[i] + t * (c.z[(i + 1) % len(c)] - c.z[i])
    n = c.winding_number(np.array([on, on]))
    assert np.all(n == 1)  # on the line counts as inside, never NaN, never flip-flop


def test_reject_bad_contours():
    with pytest.raises(ContourError, match="at least 3 distinct points"):
        Contour([0j, 1 + 0j, 0j])
    with pytest.raises(ContourError, match="zero area"):
        Contour([0j, 1 + 1j, 2 + 2j, 3 + 3j])
    with pytest.raises(ContourError, match=r"not a simple closed contour.*Self-intersection"):
        Contour([0j, 1 + 1j, 1 + 0j, 0 + 1j])  # a bow tie
    with pytest.raises(ContourError, match="Self-intersection"):
        Contour.appendix_i(5, 1, 1.5, 60)  # c > 1 winds over itself
    with pytest.raises(ContourError, match="point 1 is not finite"):
        Contour([0j, complex(np.nan, 0), 1 + 1j])
    with pytest.raises(ValueError, match="d=-1"):
        Contour.appendix_i(5, 1, 0.5, -1)


def test_geojson_and_lonlat_project_about_the_origin():
    frame = LocalFrame(-38.0, 145.0)
    # a 0.01° square: ~1113 m north-south, ~876 m east-west at 38° S
    ring = [[145.0, -38.0], [145.01, -38.0], [145.01, -37.99], [145.0, -37.99], [145.0, -38.0]]
    gj = {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]}}
    c = Contour.from_geojson(gj, frame, max_segment_m=10.0)
    assert c.area == pytest.approx(876.4 * 1110.6, rel=5e-3)
    assert len(c) > 300  # long edges were subdivided for the contour integrals
    lon, lat = zip(*ring[:-1], strict=True)
    assert Contour.from_lonlat(lon, lat, frame).area == pytest.approx(c.area, rel=1e-9)
    with pytest.raises(ContourError, match="expected a GeoJSON Polygon"):
        Contour.from_geojson({"type": "Point", "coordinates": [0, 0]})
    with pytest.raises(ContourError, match="equally long"):
        Contour.from_lonlat([145.0, 145.01], [-38.0])


def test_stage1_circle_moves_to_the_pole_when_the_centroid_is_near_the_edge():
    # a thin "C": the line centroid sits in the gap, outside the area
    theta = np.linspace(0.3, 2 * math.pi - 0.3, 200)
    outer = 100 * np.exp(1j * theta)
    inner = 80 * np.exp(1j * theta[::-1])
    c = Contour(np.r_[outer, inner])
    assert c.winding_number(np.array([c.centroid]))[0] == 0 and c.r_c == 0.0
    centre, radius = c.stage1_circle
    assert c.winding_number(np.array([centre]))[0] == 1
    assert radius == pytest.approx(10.0, rel=0.05)  # half the ring's 20 m width


def test_inset_shrinks_every_side_by_the_margin(circle):
    inner = circle.inset(20.0)
    assert inner.r_c == pytest.approx(R - 20.0, rel=1e-3)
    assert abs(inner.centroid - circle.centroid) < 1e-3 * R
    assert circle.inset(0.0) is circle
    with pytest.raises(ContourError, match="nothing"):
        circle.inset(2 * R)
