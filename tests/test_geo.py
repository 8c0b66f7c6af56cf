"""Local ENU frame round trips (geodesy is pymap3d's; this checks our use of it)."""

import numpy as np
import pytest

from swarmlink.geo import LocalFrame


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
