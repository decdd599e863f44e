"""Latitude/longitude/height to the local east-north-up frame (seed 6.5.1, eq. 6.3 heights),
pinned by analytic cases of the WGS 84 ellipsoid."""

import numpy as np
import pytest

from skycast.geometry.geodetic import (
    WGS84_A_M,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
    meridian_radius_m,
    prime_vertical_radius_m,
)

ORIGIN = {"lat0_deg": 32.88, "lon0_deg": -117.23, "h0_m": 120.0}  # a San Diego site


def test_ecef_of_the_equator_and_the_pole():
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 10.0), (0.0, WGS84_A_M + 10, 0.0),
                               atol=1e-6)
    b = WGS84_A_M * (1 - 1 / 298.257223563)  # polar semi-axis 6,356,752.314 m
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), (0.0, 0.0, b), atol=1e-6)


def test_straight_up_is_up():
    e, n, u = geodetic_to_enu(ORIGIN["lat0_deg"], ORIGIN["lon0_deg"], 220.0, **ORIGIN)
    np.testing.assert_allclose((e, n, u), (0.0, 0.0, 100.0), atol=1e-6)


def test_small_offsets_are_the_radii_of_curvature():
    """At height h: dn = (M + h) dphi, de = (N + h) cos(phi) dlambda to 1 mm at 1 km (the
    change of M along the arc is 0.7 mm), and the curvature drop of the tangent plane,
    up = -d^2 / (2 (R + h)) with R the radius of the direction, to 1 mm."""
    lat0, h0 = ORIGIN["lat0_deg"], ORIGIN["h0_m"]
    m, nr = meridian_radius_m(lat0) + h0, prime_vertical_radius_m(lat0) + h0
    dphi = 1000.0 / m  # [rad] ~ 1 km north
    e, n, u = geodetic_to_enu(lat0 + np.degrees(dphi), ORIGIN["lon0_deg"], ORIGIN["h0_m"], **ORIGIN)
    assert n == pytest.approx(1000.0, abs=1e-3)
    assert e == pytest.approx(0.0, abs=1e-6)
    assert u == pytest.approx(-1000.0**2 / (2 * m), abs=1e-3)  # -0.0786 m
    dlam = 1000.0 / (nr * np.cos(np.radians(lat0)))
    e, n, u = geodetic_to_enu(lat0, ORIGIN["lon0_deg"] + np.degrees(dlam), ORIGIN["h0_m"], **ORIGIN)
    assert e == pytest.approx(1000.0, abs=1e-3)
    assert u == pytest.approx(-1000.0**2 / (2 * nr), abs=1e-3)
    # going east along a parallel bends north of the tangent plane's east axis by
    # d^2 tan(phi) / (2 N): 0.051 m at 1 km, 32.88 deg
    assert n == pytest.approx(1000.0**2 * np.tan(np.radians(lat0)) / (2 * nr), abs=1e-3)


def test_round_trip_over_a_plant():
    rng = np.random.default_rng(0)
    e0, n0, u0 = rng.uniform(-4000, 4000, 200), rng.uniform(-4000, 4000, 200), \
        rng.uniform(-50, 300, 200)
    lat, lon, h = enu_to_geodetic(e0, n0, u0, **ORIGIN)
    e, n, u = geodetic_to_enu(lat, lon, h, **ORIGIN)
    np.testing.assert_allclose(np.c_[e, n, u], np.c_[e0, n0, u0], atol=1e-6)
