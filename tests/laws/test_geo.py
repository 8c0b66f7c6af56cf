"""Local ENU frame round trips (geodesy is pymap3d's; this checks our use of it)."""

import numpy as np
import pytest

from swarmlink.laws.geo import LocalFrame


def test_round_trip_and_scale():
    f = LocalFrame(-37.8136, 144.9631, 10.0)
    lat, lon, alt = f.to_geodetic(
        np.array([1000.0, -250.0]), np.array([500.0, 2000.0]), np.array([0.0, 0.0])
    )
    e, n, _ = f.to_local(lat, lon, alt)
    assert np.allclose(e, [1000.0, -250.0], atol=1e-6) and np.allclose(
        n, [500.0, 2000.0], atol=1e-6
    )
    # 0.001° of latitude is ~111 m
    z = f.to_complex(np.array([-37.8126]), np.array([144.9631]))
    assert z[0].imag == pytest.approx(111.0, rel=0.01) and abs(z[0].real) < 1e-6


def test_bad_origin():
    with pytest.raises(ValueError, match="lat0_deg=91"):
        LocalFrame(91.0, 0.0)


@pytest.mark.parametrize(("radius_m", "tol_m"), [(10e3, 2e-6), (50e3, 2e-6)])
def test_agrees_with_pymap3d_both_ways(radius_m: float, tol_m: float) -> None:
    """Our cached rotation and Newton inverse against pymap3d's own geodetic2enu / enu2geodetic;
    tol_m: 1 µm per ENU axis (NEWTON_TOL_M), up to √3 µm as an ECEF distance; at 50 km the pymap3d
    fallback answers for the points Newton leaves off."""
    import pymap3d

    f = LocalFrame(47.3977, 8.5456, 488.0)
    rng = np.random.default_rng(5)
    e, n = rng.uniform(-radius_m, radius_m, (2, 500))
    u = rng.uniform(-50.0, 3000.0, 500)
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, f.lat0_deg, f.lon0_deg, f.alt0_m)
    got = f.to_local(lat, lon, alt)
    want = pymap3d.geodetic2enu(lat, lon, alt, f.lat0_deg, f.lon0_deg, f.alt0_m)
    assert np.max(np.abs(np.subtract(got, want))) < 1e-8
    back = pymap3d.geodetic2ecef(*f.to_geodetic(e, n, u))
    assert np.max(np.abs(np.subtract(back, pymap3d.geodetic2ecef(lat, lon, alt)))) < tol_m
    assert all(np.ndim(v) == 0 for v in f.to_geodetic(100.0, -200.0, 5.0))  # scalars stay so


def test_near_the_pole_to_geodetic_still_inverts_to_local() -> None:
    """The origin's Jacobian is a poor guess 20 km from a pole: the pymap3d fallback answers."""
    f = LocalFrame(89.9, 10.0, 0.0)
    e, n, u = np.array([20e3, -15e3]), np.array([5e3, 20e3]), np.array([100.0, 0.0])
    back = f.to_local(*f.to_geodetic(e, n, u))
    assert np.max(np.abs(np.subtract(back, (e, n, u)))) < 1e-6


def test_across_the_antimeridian_and_a_pole_coordinates_stay_in_range() -> None:
    """Newton converges to lon 180.035 or lat 90.0035 there (a valid inverse, not a coordinate):
    such points go to pymap3d's inverse."""
    import pymap3d

    for f, e, n in ((LocalFrame(0.0, 179.99), 5000.0, 0.0), (LocalFrame(89.999, 0.0), 0.0, 500.0)):
        lat, lon, _ = f.to_geodetic(e, n, 0.0)
        assert -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0
        want = pymap3d.enu2geodetic(e, n, 0.0, f.lat0_deg, f.lon0_deg, f.alt0_m)
        assert abs(lat - want[0]) < 1e-9 and abs(lon - want[1]) < 1e-9


def test_one_point_gives_what_the_array_gives() -> None:
    """A single point runs in floats (every control tick converts one); it must answer as the
    numpy path does, bit for bit: both are pymap3d's formula with the same sin, cos and square
    root, so an agent's points converted either way are the same numbers (the fast run's bytes)."""
    f = LocalFrame(47.3977, 8.5456, 488.0)
    rng = np.random.default_rng(9)
    e, n = rng.uniform(-20e3, 20e3, (2, 500))
    u = rng.uniform(-50.0, 3000.0, 500)
    lat, lon, alt = f.to_geodetic(e, n, u)
    for k in range(500):
        one = f.to_geodetic(float(e[k]), float(n[k]), float(u[k]))
        assert tuple(map(float, one)) == (lat[k], lon[k], alt[k])
        back = f.to_local(float(lat[k]), float(lon[k]), float(alt[k]))
        assert np.allclose(back, (e[k], n[k], u[k]), rtol=0, atol=2e-6)
    le, ln, lu = f.to_local(lat, lon, alt)
    rows = zip(lat.tolist(), lon.tolist(), alt.tolist(), strict=True)
    point = np.array([f.to_local(a, b, c) for a, b, c in rows])
    assert np.array_equal(point, np.c_[le, ln, lu])


def test_point_to_geodetic_inverts_point_to_local_in_floats() -> None:
    """The agent's per-tick conversion: floats out, within NEWTON_TOL_M of the point when turned
    back, and pymap3d's answer; far or across the antimeridian it hands the point to pymap3d."""
    import pymap3d

    f = LocalFrame(47.3977, 8.5456, 488.0)
    rng = np.random.default_rng(3)
    for e, n, u in rng.uniform(-5e3, 5e3, (100, 3)).tolist():
        one = f.point_to_geodetic(e, n, u)
        assert all(type(v) is float for v in one)
        assert np.max(np.abs(np.subtract(f.point_to_local(*one), (e, n, u)))) <= 1e-6
        want = pymap3d.enu2geodetic(e, n, u, f.lat0_deg, f.lon0_deg, f.alt0_m)
        assert np.allclose(one[:2], want[:2], rtol=0, atol=1e-11)
    edge = LocalFrame(0.0, 179.99)
    lat, lon, _ = edge.point_to_geodetic(5000.0, 0.0, 0.0)
    want = pymap3d.enu2geodetic(5000.0, 0.0, 0.0, 0.0, 179.99, 0.0)
    assert -180.0 <= lon <= 180.0 and abs(lon - want[1]) < 1e-9 and abs(lat - want[0]) < 1e-9


def test_points_converted_once_answer_as_one_batch_does_bit_for_bit() -> None:
    """points_to_complex converts each point once and keeps it for every agent that asks again:
    whatever points a point came beside, its value is to_complex's of the whole batch, exactly
    (the fast run's bytes rest on it), and a full memo starts afresh without changing a value."""
    from swarmlink.laws import geo

    f = LocalFrame(-37.80, 144.96, 30.0)
    rng = np.random.default_rng(5)
    lat = (-37.80 + rng.uniform(-0.02, 0.02, 300)).tolist()
    lon = (144.96 + rng.uniform(-0.02, 0.02, 300)).tolist()
    whole = f.to_complex(np.array(lat), np.array(lon))
    for k in range(0, 300, 7):  # asked in uneven, overlapping pieces, as agents ask
        part = f.points_to_complex(lat[k : k + 13], lon[k : k + 13])
        assert all(type(z) is complex for z in part)  # plain numbers, as the laws' unit path takes
        assert part == whole[k : k + 13].tolist()
    assert np.array_equal(f.points_to_complex(lat, lon), whole)
    assert np.array_equal(LocalFrame(-37.80, 144.96, 30.0).points_to_complex(lat[::-1], lon[::-1]),
                          whole[::-1])
    small = LocalFrame(-37.80, 144.96, 30.0)
    old, geo.POINT_MEMO_MAX = geo.POINT_MEMO_MAX, 50
    try:  # pieces that overlap the last one: some points known, the rest overflowing the memo
        for k in range(0, 280, 20):
            assert np.array_equal(small.points_to_complex(lat[k : k + 40], lon[k : k + 40]),
                                  whole[k : k + 40])
            assert len(small._point_memo) <= 50
    finally:
        geo.POINT_MEMO_MAX = old
