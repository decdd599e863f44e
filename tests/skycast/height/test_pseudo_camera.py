"""Pseudo-cameras (seed eqs. 5.2-5.9) and the automatic choice of views."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.errors import BadInputError, ConfigError
from skycast.geometry.rays import directions
from skycast.height.pseudo_camera import (
    PseudoView,
    auto_views,
    calibration_matrix,
    common_sky,
    corner_points,
    dlt_homography,
    pixel_corners,
    pseudo_camera,
    view_rotation,
)


@pytest.mark.parametrize("zen,az", [(0.0, 0.0), (20.0, 60.0), (45.0, 200.0), (80.0, 359.0)])
def test_view_rotation_is_eq_5_2(zen, az):
    R = view_rotation(zen, az)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # the optical axis n (third row) points at (zenith, azimuth); e_x is horizontal
    assert np.allclose(R[2], directions(zen, az), atol=1e-12)
    assert R[0, 2] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.cross(R[0], R[1]), R[2], atol=1e-12)


def test_dlt_recovers_a_homography():
    rng = np.random.default_rng(1)
    H = np.array([[1.2, 0.1, 30.0], [-0.05, 0.9, -12.0], [1e-4, -2e-4, 1.0]])
    src = rng.uniform(0, 500, (8, 2))
    d = np.c_[src, np.ones(8)] @ H.T
    dst = d[:, :2] / d[:, 2:]
    assert np.allclose(dlt_homography(src, dst), H, rtol=1e-8, atol=1e-9)
    with pytest.raises(BadInputError):
        dlt_homography(src[:3], dst[:3])


def test_calibration_matrix_maps_the_corners_eq_5_8():
    v = PseudoView(10.0, 30.0, 80.0, 60.0, 400, 300)
    K = calibration_matrix(v)
    cam = corner_points(v.fov_h_deg, v.fov_v_deg)
    px = cam @ K.T
    assert np.allclose(px[:, :2] / px[:, 2:], pixel_corners(400, 300), atol=1e-9)
    # symmetric window: K is affine, no skew, principal point at the centre, y scale negative
    assert np.allclose(K[2], [0, 0, 1], atol=1e-12) and abs(K[0, 1]) < 1e-9
    assert K[0, 2] == pytest.approx(199.5) and K[1, 2] == pytest.approx(149.5)
    assert K[0, 0] == pytest.approx(199.5 / np.tan(np.radians(40.0)))
    assert K[1, 1] == pytest.approx(-149.5 / np.tan(np.radians(30.0)))


def test_projection_matrix_eq_5_6():
    v = PseudoView(15.0, 100.0, 70.0, 70.0, 256, 256)
    c = np.array([300.0, -200.0, 5.0])
    cam = pseudo_camera(v, c)
    X = c + 3000.0 * directions(15.0, 100.0)  # on the optical axis
    x = cam.P @ np.r_[X, 1.0]
    assert np.allclose(x[:2] / x[2], [127.5, 127.5], atol=1e-6)


def test_common_sky_and_no_common_sky():
    sky = common_sky([0, 0, 0], [1000.0, 0, 0], 1000.0, max_zenith_deg=60.0)
    r = 1000.0 * np.tan(np.radians(60.0))
    assert np.allclose(sky.center_en_m, [500.0, 0.0])
    assert sky.half_along_m == pytest.approx(r - 500.0)
    assert sky.half_across_m == pytest.approx(np.sqrt(r * r - 500.0**2))
    assert sky.baseline_azimuth_deg == pytest.approx(90.0)
    with pytest.raises(BadInputError, match="no common sky") as err:
        common_sky([0, 0, 0], [5000.0, 0, 0], 500.0, max_zenith_deg=70.0, source="pair.yaml")
    assert "pair.yaml" in str(err.value)


def test_auto_views_share_orientation_and_centre_on_the_common_sky():
    c1, c2 = np.zeros(3), np.array([700.0, 700.0, 0.0])
    v1, v2 = auto_views(c1, c2, height_range_m=(500.0, 8000.0), max_size_px=300)
    assert v1.zenith_deg == v2.zenith_deg == 0.0
    assert v1.azimuth_deg == pytest.approx(45.0)
    assert max(v1.width_px, v1.height_px) == 300
    h0 = np.sqrt(500.0 * 8000.0)
    mid = np.array([350.0, 350.0, h0])  # cameras at one height: the baseline's midpoint
    for v, c in ((v1, c1), (v2, c2)):
        x = pseudo_camera(v, c).P @ np.r_[mid, 1.0]
        assert np.allclose(x[:2] / x[2], [(v.width_px - 1) / 2, (v.height_px - 1) / 2],
                           atol=1e-6)
    with pytest.raises(ConfigError):
        auto_views(c1, c2, height_range_m=(8000.0, 500.0))


def test_auto_views_reach_toward_the_horizon_only_when_needed():
    """The common sky within the preferred 60 deg when it is wide enough; up to the limit for
    wide baselines under low cloud."""
    c1 = np.zeros(3)
    v, _ = auto_views(c1, np.array([100.0, 0.0, 0.0]), height_range_m=(1000.0, 4000.0))
    half_across = np.tan(np.radians(v.fov_h_deg / 2))
    assert half_across == pytest.approx(np.sqrt(np.tan(np.radians(60.0)) ** 2 - 0.025**2),
                                        rel=1e-3)
    v, _ = auto_views(c1, np.array([2000.0, 0.0, 0.0]), height_range_m=(600.0, 600.5),
                      max_zenith_deg=75.0)
    sky = common_sky(c1, [2000.0, 0.0, 0.0], float(np.sqrt(600.0 * 600.5)),
                     max_zenith_deg=75.0)
    assert sky.half_along_m > 0.5 * 600.0
    assert np.tan(np.radians(v.fov_v_deg / 2)) * 600.0 >= 0.5 * 600.0 - 1.0


def test_pseudo_view_checks():
    with pytest.raises(ConfigError):
        PseudoView(0.0, 0.0, 180.0, 60.0, 100, 100)
    with pytest.raises(ConfigError):
        PseudoView(95.0, 0.0, 60.0, 60.0, 100, 100)
