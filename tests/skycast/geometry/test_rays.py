"""Analytic cases pinning the shared ray geometry (eqs. 6.1-6.2), so that twin truth and the
stages built on skycast.geometry cannot share a bug that cancels out."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skycast.geometry.rays import (
    ViewVectors,
    angles_from_directions,
    directions,
    layer_intersection,
    layer_to_angles,
    scattering_angle_deg,
    sun_ray_layer_points,
)


def test_directions_axes():
    assert np.allclose(directions(0.0, 123.0), [0, 0, 1])
    assert np.allclose(directions(90.0, 0.0), [0, 1, 0], atol=1e-15)  # north horizon
    assert np.allclose(directions(90.0, 90.0), [1, 0, 0], atol=1e-15)  # east horizon
    z, a = angles_from_directions(np.array([[1.0, 0.0, 1.0], [0.0, -2.0, 0.0]]))
    assert np.allclose(z, [45.0, 90.0]) and np.allclose(a, [90.0, 180.0])


def test_flat_layer_at_known_sun_angle():
    # Sun at 45 deg zenith in the east: the sun ray from the origin meets a 1 km layer 1 km east
    # (TWIN-NOTES: "at 45 deg zenith 1 km of height moves the shadow 1 km").
    e, n = sun_ray_layer_points([0.0, 0.0, 0.0], 1000.0, 45.0, 90.0)
    assert e == pytest.approx(1000.0, abs=1e-9) and n == pytest.approx(0.0, abs=1e-9)
    # a ground point 200 m up sees the same layer 800 m away; (x, y) ground input has up = 0
    e, n = sun_ray_layer_points(np.array([[10.0, 20.0, 200.0], [10.0, 20.0, 0.0]]), 1000.0,
                                45.0, 90.0)
    assert np.allclose(e, [810.0, 1010.0]) and np.allclose(n, [20.0, 20.0])
    e2, n2 = sun_ray_layer_points(np.array([[10.0, 20.0]]), 1000.0, 45.0, 90.0)
    assert np.allclose([e2[0], n2[0]], [1010.0, 20.0])
    # sun at 60 deg zenith due south, 2 km layer: 2000 tan 60 = 3464.10 m south
    e, n = sun_ray_layer_points([0.0, 0.0, 0.0], 2000.0, 60.0, 180.0)
    assert n == pytest.approx(-2000.0 * np.sqrt(3.0), abs=1e-9)
    assert e == pytest.approx(0.0, abs=1e-9)


def test_layer_intersection_no_hit_is_nan():
    e, n = layer_intersection([0, 0, 0], np.array([10.0, 90.0, 95.0, 88.0]), 0.0, 1000.0,
                              max_zenith_deg=85.0)
    assert np.isfinite(e[0]) and np.isnan(e[1:]).all()
    e, n = layer_intersection([0, 0, 1500.0], 10.0, 0.0, 1000.0)  # layer below the origin
    assert np.isnan(e) and np.isnan(n)


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 85), st.floats(0, 360, exclude_max=True), st.floats(100, 10000),
       st.floats(-500, 500), st.floats(-500, 500), st.floats(0, 50))
def test_layer_round_trip(zen, az, h, e0, n0, u0):
    e, n = layer_intersection([e0, n0, u0], zen, az, h)
    z2, a2 = layer_to_angles([e0, n0, u0], e, n, h)
    assert z2 == pytest.approx(zen, abs=1e-7)
    if zen > 1e-6:
        assert (a2 - az + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-6)
    # distance on the layer is (h - u0) tan(zen)
    assert np.hypot(e - e0, n - n0) == pytest.approx((h - u0) * np.tan(np.radians(zen)),
                                                     rel=1e-9, abs=1e-6)


def test_scattering_angle():
    # same azimuth: difference of zeniths; opposite azimuths: their sum; zenith pixel: sun zenith
    assert scattering_angle_deg(30.0, 0.0, 50.0, 0.0) == pytest.approx(20.0)
    assert scattering_angle_deg(30.0, 0.0, 30.0, 180.0) == pytest.approx(60.0)
    assert scattering_angle_deg(0.0, 77.0, 40.0, 210.0) == pytest.approx(40.0)
    # two horizon points 90 deg apart in azimuth are 90 deg apart
    assert scattering_angle_deg(90.0, 0.0, 90.0, 90.0) == pytest.approx(90.0)
    # tiny angles stay accurate (haversine): 1 arcsec
    assert scattering_angle_deg(45.0, 10.0, 45.0 + 1 / 3600, 10.0) == pytest.approx(1 / 3600,
                                                                                  rel=1e-6)
    rng = np.random.default_rng(1)
    z1, a1, z2, a2 = rng.uniform(0, 90, 4), rng.uniform(0, 360, 4), rng.uniform(0, 90, 4), \
        rng.uniform(0, 360, 4)
    dot = (directions(z1, a1) * directions(z2, a2)).sum(-1)
    assert np.allclose(scattering_angle_deg(z1, a1, z2, a2), np.degrees(np.arccos(dot)))


def test_scattering_angle_of_a_camera_array_equals_the_haversine_form():
    """The chord form of a camera's cached view vectors (ViewVectors) against the haversine
    form of small inputs, pixel by pixel, NaN where the view is undefined."""
    rng = np.random.default_rng(4)
    zen = rng.uniform(0.0, 90.0, (80, 80)).astype(np.float32)
    az = rng.uniform(0.0, 360.0, (80, 80)).astype(np.float32)
    zen[0, :5] = np.nan
    vv = ViewVectors(zen, az)
    for sz, sa in ((40.0, 130.0), (float(zen[3, 3]), float(az[3, 3])), (5.0, 0.0)):
        fast = vv.scattering_deg(sz, sa)
        again = vv.scattering_deg(sz, sa)
        slow = np.array([[scattering_angle_deg(float(z), float(a), sz, sa)
                          for z, a in zip(rz, ra, strict=True)] for rz, ra in zip(zen, az,
                                                                                  strict=True)])
        np.testing.assert_allclose(fast, slow, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(scattering_angle_deg(zen, az, sz, sa), slow, atol=1e-9,
                                   equal_nan=True)
        np.testing.assert_array_equal(fast, again)
    assert np.isnan(fast[0, :5]).all() and np.isfinite(fast[1:]).all()
    assert vv.scattering_deg(float(zen[3, 3]), float(az[3, 3]))[3, 3] < 1e-4
    # the result does not depend on whether the caller's arrays are writeable
    zen.flags.writeable = az.flags.writeable = False
    np.testing.assert_array_equal(scattering_angle_deg(zen, az, 40.0, 130.0),
                                  scattering_angle_deg(zen.copy(), az.copy(), 40.0, 130.0))


def test_one_direction_for_all_origins_gives_the_per_origin_crossings_to_the_bit():
    """``layer_intersection`` takes the tangent once when the direction is one scalar (the sun
    for every ground point of a forecast); the crossings equal those of the same direction
    given once per origin, exactly, including origins above the layer and suns at or below
    ``max_zenith_deg`` / the horizon."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        n = 500
        o = rng.uniform(-5000, 5000, (n, 3)) * [1.0, 1.0, 0.4]
        h = float(rng.uniform(100, 3000))
        zen = float(rng.choice([rng.uniform(0, 90), 85.0, 90.0, 95.0]))
        az = float(rng.uniform(0, 360))
        e1, n1 = layer_intersection(o, zen, az, h, max_zenith_deg=85.0)
        e2, n2 = layer_intersection(o, np.full(n, zen), np.full(n, az), h, max_zenith_deg=85.0)
        np.testing.assert_array_equal(e1, e2)
        np.testing.assert_array_equal(n1, n2)
