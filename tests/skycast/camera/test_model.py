"""Camera model (seed section 3.3): known geometry, OpenCV reference, round trips."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError, ConfigError
from skycast.geometry.projections import g_forward, g_inverse
from skycast.geometry.rotations import angles_from_rotation, rotation_from_angles


def test_simple_equisolid_rings_and_orientation():
    # rotation 270: the camera +x axis (columns) points west, so north is up (smaller rows)
    # and east is to the left, as seen looking up at the sky.
    m = CameraModel.simple(image_size=(1000, 1000), center_xy_px=(500.0, 480.0), radius_px=400.0,
                           rotation_deg=270.0)
    x, y = m.project(0.0, 123.0)
    assert x == pytest.approx(500.0, abs=1e-9) and y == pytest.approx(480.0, abs=1e-9)
    x, y = m.project(90.0, 0.0)  # north horizon: straight up
    assert x == pytest.approx(500.0, abs=1e-9) and y == pytest.approx(80.0, abs=1e-9)
    x, y = m.project(90.0, 90.0)  # east horizon: left
    assert x == pytest.approx(100.0, abs=1e-9) and y == pytest.approx(480.0, abs=1e-9)
    # equisolid radius at 60 deg: R / sin(45) * sin(30)
    x, y = m.project(60.0, 270.0)
    assert x - 500.0 == pytest.approx(400.0 / np.sin(np.pi / 4) * 0.5, abs=1e-9)
    # below the horizon of a level camera: outside the field of view
    assert np.isnan(m.project(95.0, 0.0)[0])


def test_mirrored_flips_east_west():
    kw = dict(image_size=(1000, 1000), center_xy_px=(500.0, 500.0), radius_px=400.0,
              rotation_deg=270.0)
    plain, mirror = CameraModel.simple(**kw), CameraModel.simple(mirrored=True, **kw)
    x1, y1 = plain.project(50.0, 30.0)
    x2, y2 = mirror.project(50.0, 30.0)
    # the mirror flips the camera y axis: same column, row reflected about y0
    assert x1 == pytest.approx(x2) and (y1 - 500.0) == pytest.approx(-(y2 - 500.0))


def test_tilt_moves_zenith_toward_tilt_azimuth():
    m = CameraModel.simple(image_size=(1000, 1000), center_xy_px=(500.0, 500.0), radius_px=400.0,
                           rotation_deg=90.0, tilt_deg=10.0, tilt_azimuth_deg=90.0)
    # optical axis leans east by 10 deg: the direction (zenith 10, azimuth 90) is the centre
    x, y = m.project(10.0, 90.0)
    assert x == pytest.approx(500.0, abs=1e-9) and y == pytest.approx(500.0, abs=1e-9)
    # the zenith is 10 deg off axis toward -x (west side of the image, since +x points east)
    x, y = m.project(0.0, 0.0)
    r = 400.0 / np.sin(np.pi / 4) * np.sin(np.radians(5.0))
    assert x == pytest.approx(500.0 - r, abs=1e-9) and y == pytest.approx(500.0, abs=1e-9)


@pytest.mark.parametrize("rot,tilt,taz,mir", [(0, 0, 0, False), (47.91, 2.46, 140.16, False),
                                              (300.0, 25.0, 10.0, True), (90, 0, 0, True)])
def test_pose_angles_round_trip(rot, tilt, taz, mir):
    R = rotation_from_angles(rot, tilt, taz, mir)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.sign(np.linalg.det(R)) == (-1 if mir else 1)
    r2, t2, a2, m2 = angles_from_rotation(R)
    assert (r2 - rot + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-9)
    assert t2 == pytest.approx(tilt, abs=1e-9)
    if tilt > 0:
        assert (a2 - taz + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-9)
    assert m2 == mir


@pytest.mark.parametrize("proj", ["equisolid", "equidistant", "stereographic", "orthographic",
                                  "perspective"])
def test_projection_inverse(proj):
    th = np.linspace(0.0, np.radians(80.0), 50)
    assert np.allclose(g_inverse(g_forward(th, proj), proj), th, atol=1e-12)


def test_against_opencv_fisheye():
    """Equidistant + odd residual terms is OpenCV's fisheye model (Kannala-Brandt)."""
    rng = np.random.default_rng(3)
    D = np.array([0.02, -0.01, 0.003, -0.0005])
    fx, fy, cx, cy, alpha = 500.0, 502.0, 640.0, 480.0, 0.001
    rvec = np.array([0.05, -0.03, 1.2])
    R, _ = cv2.Rodrigues(rvec)
    k = (0.0, D[0], 0.0, D[1], 0.0, D[2], 0.0, D[3])  # k2..k9: theta^3, ^5, ^7, ^9
    m = CameraModel.from_matrix(R, projection="equidistant", image_size=(1280, 960),
                                alpha_x_px=fx, alpha_y_px=fy, skew=alpha * fx, x0_px=cx,
                                y0_px=cy, k=k)
    zen = rng.uniform(0, 85, 200)
    az = rng.uniform(0, 360, 200)
    x, y = m.project(zen, az)
    d = np.stack([np.sin(np.radians(zen)) * np.sin(np.radians(az)),
                  np.sin(np.radians(zen)) * np.cos(np.radians(az)),
                  np.cos(np.radians(zen))], axis=-1)
    # keep directions in front of the camera (OpenCV fisheye projects theta < 90 deg)
    front = (d @ R.T)[:, 2] > 0.05
    K = np.array([[fx, alpha * fx, cx], [0, fy, cy], [0, 0, 1.0]])
    pts, _ = cv2.fisheye.projectPoints(d[front].reshape(-1, 1, 3), rvec, np.zeros(3), K, D,
                                       alpha=alpha)
    assert np.max(np.abs(pts[:, 0, 0] - x[front])) < 1e-6
    assert np.max(np.abs(pts[:, 0, 1] - y[front])) < 1e-6


def _random_model(draw_vals) -> CameraModel:
    (proj, a, aspect, skew, cx, cy, rot, tilt, taz, mir, kscale, pscale, seed) = draw_vals
    rng = np.random.default_rng(seed)
    k = tuple(rng.normal(0.0, kscale, 8) / np.arange(2, 10) ** 2)
    p = (rng.normal(0, pscale), rng.normal(0, pscale), rng.normal(0, 0.1), rng.normal(0, 0.05))
    return CameraModel(projection=proj, image_size=(2000, 2000), alpha_x_px=a,
                       alpha_y_px=a * aspect, skew=skew, x0_px=cx, y0_px=cy, rotation_deg=rot,
                       tilt_deg=tilt, tilt_azimuth_deg=taz, mirrored=mir, k=k, p=p)


model_params = st.tuples(
    st.sampled_from(["equisolid", "equidistant", "stereographic", "orthographic"]),
    st.floats(300, 800), st.floats(0.99, 1.01), st.floats(-0.5, 0.5), st.floats(900, 1100),
    st.floats(900, 1100), st.floats(0, 360), st.floats(0, 20), st.floats(0, 360), st.booleans(),
    st.floats(0, 0.01), st.floats(0, 2e-4), st.integers(0, 2**31 - 1))


@settings(max_examples=25, deadline=None)
@given(model_params)
def test_forward_backward_round_trip(vals):
    """project(backproject(x)) == x within 0.01 px over the whole image circle."""
    m = _random_model(vals)
    radial = m.radial(np.linspace(0, np.pi / 2, 200))
    if np.any(np.diff(radial) <= 0):  # not a valid (one-to-one) lens
        return
    rng = np.random.default_rng(vals[-1])
    # pixels filling the image circle: forward-project random camera rays with theta <= 90
    # (an orthographic lens has d r / d theta = 0 at 90 deg: not invertible at the rim itself)
    th_max = np.radians(85.0) if m.projection == "orthographic" else np.pi / 2
    theta = np.arccos(rng.uniform(np.cos(th_max), 1, 3000))
    phi = rng.uniform(-np.pi, np.pi, 3000)
    theta[:50] = th_max  # the rim
    from skycast.camera.model import forward_calibrated
    xh, yh = forward_calibrated(theta, phi, m.projection, m.k_array, m.p_array)
    x, y = m._cam_to_pixel(xh, yh)
    zen, az = m.backproject(x, y)
    assert np.all(np.isfinite(zen))
    x2, y2 = m.project(zen, az)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 0.01
    # and the other way: direction -> pixel -> direction
    zen2, az2 = m.backproject(x2, y2)
    assert np.nanmax(np.abs(zen2 - zen)) < 1e-4


def test_seed_backward_model_alone_is_accurate():
    """The fitted backward model of eqs. 3.13-3.17 (no Newton polish) for seed-like distortion."""
    m = CameraModel(projection="equisolid", image_size=(2048, 2048), alpha_x_px=601.3,
                    alpha_y_px=601.4, skew=0.002, x0_px=872.0, y0_px=883.0, rotation_deg=47.9,
                    tilt_deg=2.46, tilt_azimuth_deg=140.2,
                    k=(0.003, -0.002, 0.001, 0, 0, 0, 0, 0), p=(1e-4, -2e-4, 0.1, 0.01))
    mb = m.with_backward_fit()
    assert len(mb.b) == 8 and len(mb.q) == 5
    yy, xx = np.mgrid[0:2048:16, 0:2048:16].astype(float)
    zen, az = mb.backproject(xx, yy, refine=False)
    x, y = mb.project(zen, az)
    err = np.hypot(x - xx, y - yy)
    assert np.isfinite(err).sum() > 0.5 * np.pi * 850**2 / 256
    assert np.nanmax(err) < 0.05


def test_view_directions_raster():
    m = CameraModel.simple(image_size=(64, 48), center_xy_px=(31.5, 23.5), radius_px=22.0)
    zen, az = m.view_directions(48, 64)
    assert zen.shape == (48, 64)
    assert np.isnan(zen[0, 0]) and np.isfinite(zen[24, 32])
    assert np.nanmax(zen) <= 90.0
    with pytest.raises(BadInputError):
        m.view_directions(64, 48)


def test_serialisation_round_trip_and_errors():
    m = CameraModel(projection="equisolid", image_size=(64, 64), alpha_x_px=20.0,
                    alpha_y_px=20.1, skew=0.01, x0_px=32.0, y0_px=31.0, rotation_deg=10.0,
                    tilt_deg=3.0, tilt_azimuth_deg=200.0, k=(0.001,) + (0.0,) * 7)
    d = json.loads(json.dumps(m.to_dict()))
    assert CameraModel.from_dict(d) == m
    with pytest.raises(ConfigError, match="unknown keys"):
        CameraModel.from_dict({**d, "focal": 1})
    with pytest.raises(ConfigError, match="projection"):
        CameraModel.simple(projection="fisheye", image_size=(64, 64), center_xy_px=(32, 32),
                           radius_px=30)
    with pytest.raises(ConfigError, match="k"):
        m.replace(k=(0.1, 0.2))
    with pytest.raises(ConfigError, match="tilt_deg"):
        m.replace(tilt_deg=95.0)
