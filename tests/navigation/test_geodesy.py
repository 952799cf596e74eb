"""Flat-earth NED conversions about home."""

import numpy as np
import pytest

from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin, lla_to_ned, ned_to_lla


@pytest.mark.parametrize("ned", [(0, 0, 0), (100, -250, -30), (-2000, 1500, 5)])
def test_roundtrip(ned):
    lat, lon, alt = ned_to_lla(np.array(ned, float), DEFAULT_HOME)
    np.testing.assert_allclose(lla_to_ned(lat, lon, alt, DEFAULT_HOME), ned, atol=1e-6)


def test_one_degree_of_latitude_is_about_111_km():
    o = GeoOrigin(45.0, 0.0, 0.0)
    assert lla_to_ned(46.0, 0.0, 0.0, o)[0] == pytest.approx(111_132, rel=2e-3)


def test_altitude_up_is_negative_down():
    assert lla_to_ned(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m + 10, DEFAULT_HOME)[2] == -10


def test_longitude_wraps_across_antimeridian():
    o = GeoOrigin(0.0, 179.9999, 0.0)
    assert lla_to_ned(0.0, -179.9999, 0.0, o)[1] == pytest.approx(22.26, abs=0.05)
