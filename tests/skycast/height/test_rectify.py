"""Column-wise rectification and pseudo-images (seed Algorithms 2-4, eqs. 5.10-5.11)."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.camera.model import CameraModel
from skycast.geometry.rays import angles_from_directions, directions
from skycast.height.pseudo_camera import PseudoView, auto_views, pseudo_camera
from skycast.height.rectify import (
    column_rectification,
    disparity_band,
    fundamental_matrix,
    pixel_directions,
    pseudo_image,
    rectify_pair,
)


def _project(P, X):
    x = np.c_[X, np.ones(len(X))] @ P.T
    return x[:, :2] / x[:, 2:]


@pytest.mark.parametrize("e", [(900.0, -400.0, 1.0), (-50.0, 3000.0, 1.0), (1.0, 0.2, 0.0),
                               (120.0, 80.0, -2.0)])
def test_algorithm_2_sends_the_epipole_to_infinity_along_y(e):
    H = column_rectification(np.array(e), (99.5, 79.5))
    he = H @ np.array(e)
    assert abs(he[0]) < 1e-9 * np.linalg.norm(he) and abs(he[2]) < 1e-9 * np.linalg.norm(he)
    c = H @ np.array([99.5, 79.5, 1.0])
    assert np.allclose(c[:2] / c[2], [99.5, 79.5])  # the point of interest stays
    assert H[2, 2] > 0


def _points(c1, zen, az, n, rng):
    """Random points at 1-5 km around a view direction of camera 1."""
    d = directions(zen + rng.uniform(-15, 15, n), az + rng.uniform(-20, 20, n))
    h = rng.uniform(1000.0, 5000.0, n)
    return c1 + d * (h / d[:, 2])[:, None]


@pytest.mark.parametrize("views,flip", [
    # the seed's verged set-up: each camera its own view zenith and azimuth
    (((20.0, 60.0), (25.0, 50.0)), False),
    # cameras looking toward each other: image 2 is flipped to keep the ordering
    (((35.0, 90.0), (35.0, 270.0)), True),
])
def test_rectified_pair_shares_columns_and_order(views, flip):
    rng = np.random.default_rng(4)
    c1, c2 = np.zeros(3), np.array([1500.0, 0.0, -5.0]) if flip else np.array([800.0, 300.0, -5.0])
    (z1, a1), (z2, a2) = views
    cam1 = pseudo_camera(PseudoView(z1, a1, 80.0, 80.0, 300, 300), c1)
    cam2 = pseudo_camera(PseudoView(z2, a2, 80.0, 80.0, 300, 300), c2)
    pair = rectify_pair(cam1, cam2)
    assert pair.flipped is flip
    X = _points(c1, z1, a1, 400, rng)
    x1, x2 = _project(pair.P1, X), _project(pair.P2, X)
    # epipolar lines are the same columns (Algorithms 2 and 3)
    assert np.max(np.abs(x1[:, 0] - x2[:, 0])) < 1e-6
    h1, h2 = np.c_[x1, np.ones(400)], np.c_[x2, np.ones(400)]
    F = fundamental_matrix(pair.P1, pair.P2)
    assert np.max(np.abs(np.einsum("ij,jk,ik->i", h2, F, h1))) < 1e-9
    # ordering: two points of one epipolar plane at one height keep their order in both images
    d = pixel_directions(pair, 1, np.full(2, 150.0), np.array([100.0, 110.0]))
    P = c1 + d * (3000.0 / d[:, 2])[:, None]
    y1, y2 = _project(pair.P1, P)[:, 1], _project(pair.P2, P)[:, 1]
    assert (y1[1] - y1[0]) * (y2[1] - y2[0]) > 0


def test_pixel_directions_invert_the_rectified_camera():
    v1, v2 = auto_views(np.zeros(3), np.array([600.0, -300.0, 3.0]),
                        height_range_m=(400.0, 6000.0), max_size_px=200)
    pair = rectify_pair(pseudo_camera(v1, np.zeros(3)),
                        pseudo_camera(v2, np.array([600.0, -300.0, 3.0])))
    yy, xx = np.mgrid[0:200:17, 0:200:13].astype(float)
    d = pixel_directions(pair, 1, xx.ravel(), yy.ravel())
    X = d * 2000.0
    assert np.allclose(_project(pair.P1, X), np.c_[xx.ravel(), yy.ravel()], atol=1e-8)


def test_pseudo_image_samples_the_calibrated_fisheye():
    """Algorithm 4: the pseudo-image of a fisheye image holding cos(zenith) of each pixel's
    direction (distorted, tilted camera) holds cos(zenith) of its own pixels' directions."""
    model = CameraModel(projection="equisolid", image_size=(240, 240), alpha_x_px=80.0,
                        alpha_y_px=80.0, skew=0.0, x0_px=120.3, y0_px=119.6, rotation_deg=7.0,
                        tilt_deg=1.2, tilt_azimuth_deg=30.0, k=(0.0, -0.004, 0, 0, 0, 0, 0, 0)
                        ).with_backward_fit()
    zen, _ = model.view_directions(240, 240)
    img = np.cos(np.radians(zen)).astype(np.float32)
    c2 = np.array([500.0, 500.0, 0.0])
    v1, v2 = auto_views(np.zeros(3), c2, height_range_m=(500.0, 5000.0), max_size_px=120)
    pair = rectify_pair(pseudo_camera(v1, np.zeros(3)), pseudo_camera(v2, c2))
    out, ok = pseudo_image(img, model, pair, 1)
    m, n = pair.shape
    yy, xx = np.mgrid[0:m, 0:n].astype(float)
    z, _ = angles_from_directions(pixel_directions(pair, 1, xx, yy))
    assert ok.mean() > 0.9
    err = np.abs(out[ok] - np.cos(np.radians(z[ok])))
    assert np.max(err) < 0.01  # bilinear sampling of a smooth field, 80 px per radian
    cls, okc = pseudo_image((zen < 45).astype(np.uint8), model, pair, 1, nearest=True)
    assert cls.dtype == np.uint8 and set(np.unique(cls[okc])) <= {0, 1}


def test_disparity_band_contains_every_height_of_the_range():
    c2 = np.array([900.0, 200.0, -6.0])
    v1, v2 = auto_views(np.zeros(3), c2, height_range_m=(500.0, 8000.0), max_size_px=160)
    pair = rectify_pair(pseudo_camera(v1, np.zeros(3)), pseudo_camera(v2, c2))
    k_lo, k_hi, k_mid = disparity_band(pair, (500.0, 8000.0))
    m, n = pair.shape
    rows = np.array([20, 80, 140]) * m // 160
    cols = np.array([30, 80, 130]) * n // 160
    for h in (500.0, 1200.0, 4000.0, 8000.0):
        d = pixel_directions(pair, 1, cols.astype(float), rows.astype(float))
        X = d * ((h - 0.0) / d[:, 2])[:, None]
        x2 = _project(pair.P2, X)
        assert np.allclose(x2[:, 0], cols, atol=1e-6)
        k = x2[:, 1] - rows
        ok = k_lo[rows, cols] <= k_hi[rows, cols]
        assert np.all((k >= k_lo[rows, cols] - 1e-9)[ok] & (k <= k_hi[rows, cols] + 1e-9)[ok])
    assert np.nanmin(k_hi - k_lo) >= 1
