"""Sun-based calibration (seed section 3.5) against synthetic truth and the real Stanford track."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from skycast.camera.calibrate import calibrate
from skycast.camera.initial import dlt_rotation, hough_image_circle
from skycast.camera.model import CameraModel
from skycast.camera.solar import solar_hour_angle, sun_position
from skycast.camera.track import DriftWarning, drift_check, error_metrics, measurement_error
from skycast.camera.uncertainty import (
    run_trials,
    seed_case3_truth,
    summarize,
    synthetic_arc,
)
from skycast.errors import BadInputError
from skycast.geometry.rays import directions
from skycast.geometry.rotations import rotation_from_angles

STANFORD = (37.424107, -122.174199, 30.0)


@pytest.fixture(scope="module")
def truth():
    return seed_case3_truth()


@pytest.fixture(scope="module")
def arc(truth):
    return synthetic_arc(truth)


def test_synthetic_arc_matches_seed_size(arc):
    # seed section 3.6.3: Q = 1673 points every 30 s on 2013-05-13 at SGP
    assert 1600 <= arc["x_px"].size <= 1700


def test_error_metrics_eq_3_25():
    dx = np.array([3.0, -1.0, 0.0, 2.0])
    dy = np.array([4.0, 0.0, 1.0, 0.0])
    m = error_metrics(dx, dy)
    assert m["rmse_px"] == pytest.approx(np.sqrt((25 + 1 + 1 + 4) / 4))
    assert m["mae_px"] == pytest.approx((5 + 1 + 1 + 2) / 4)
    mx, my = dx.mean(), dy.mean()
    assert m["std_px"] == pytest.approx(np.sqrt(np.mean((dx - mx) ** 2 + (dy - my) ** 2)))


def test_measurement_error_recovers_noise(arc):
    rng = np.random.default_rng(5)
    sig = 2.0
    xn = arc["x_px"] + rng.normal(0, sig, arc["x_px"].size)
    yn = arc["y_px"] + rng.normal(0, sig, arc["x_px"].size)
    m = measurement_error(xn, yn, arc["hour_angle_deg"], np.zeros(xn.size))
    # 2-D displacement STD of isotropic noise is sigma * sqrt(2) (minus 10 of 1650 dof)
    assert m["std_m_px"] == pytest.approx(sig * np.sqrt(2), rel=0.05)


@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("normalize", [False, True])
def test_dlt_recovers_rotation(mirrored, normalize):
    R = rotation_from_angles(47.91, 2.46, 140.16, mirrored)
    rng = np.random.default_rng(1)
    d = directions(rng.uniform(0, 85, 300), rng.uniform(0, 360, 300))
    rays = d @ R.T
    R2 = dlt_rotation(rays, d, normalize=normalize)
    assert np.allclose(R2, R, atol=1e-10)


def test_dlt_rotation_with_noise_is_close():
    """Noisy rays (about 0.1 deg) from a one-day arc: the DLT pose is within 0.5 deg."""
    truth = seed_case3_truth()
    a = synthetic_arc(truth)
    R = truth.R
    d = directions(a["zenith_deg"], a["azimuth_deg"])
    rng = np.random.default_rng(2)
    rays = d @ R.T + rng.normal(0, 2e-3, d.shape)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    R2 = dlt_rotation(rays, d)
    ang = np.degrees(np.arccos(np.clip((np.trace(R2.T @ R) - 1) / 2, -1, 1)))
    assert ang < 0.5


def test_noise_free_arc_recovers_truth(truth, arc):
    res = calibrate(arc["x_px"], arc["y_px"], arc["zenith_deg"], arc["azimuth_deg"],
                    image_size=truth.image_size, center_xy_px=(1024.0, 1024.0), radius_px=870.0)
    m = res.model
    assert res.rmse_px < 1e-3
    assert m.alpha_x_px == pytest.approx(truth.alpha_x_px, abs=0.01)
    assert m.x0_px == pytest.approx(truth.x0_px, abs=0.02)
    assert m.y0_px == pytest.approx(truth.y0_px, abs=0.02)
    assert m.tilt_deg == pytest.approx(truth.tilt_deg, abs=1e-3)
    assert m.tilt_azimuth_deg == pytest.approx(truth.tilt_azimuth_deg, abs=0.05)
    assert m.rotation_deg == pytest.approx(truth.rotation_deg, abs=1e-3)


def test_full_model_fits_distorted_lens():
    """A lens with residual radial distortion (orthogonal to g_o, as the constraint requires)
    and decentering, four days of noise-free data: stage 3 recovers it exactly."""
    from skycast.camera.calibrate import _orth_integrals

    orth = _orth_integrals("equisolid", np.pi / 2)
    k2 = 0.02
    k = (k2, -k2 * orth[0] / orth[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    truth = CameraModel(projection="equisolid", image_size=(2048, 2048), alpha_x_px=601.3,
                        alpha_y_px=601.3, skew=0.0, x0_px=1020.0, y0_px=1030.0,
                        rotation_deg=300.0, tilt_deg=3.0, tilt_azimuth_deg=200.0,
                        k=k, p=(1e-3, -1e-3, 0.0, 0.0))
    zen, az = [], []
    for day in ("2013-03-20", "2013-05-13", "2013-06-21", "2013-09-01"):
        a = synthetic_arc(truth, date=day, step_s=120)
        zen.append(a["zenith_deg"])
        az.append(a["azimuth_deg"])
    zen, az = np.concatenate(zen), np.concatenate(az)
    x, y = truth.project(zen, az)
    res = calibrate(x, y, zen, az, image_size=(2048, 2048), select="full")
    rm = [s["rmse_px"] for s in res.stages]
    assert rm[0] > 1.0 and rm[1] > 0.2  # the distortion is visible to the simpler stages
    assert res.stage == 3 and res.rmse_px < 0.01
    assert res.model.x0_px == pytest.approx(1020.0, abs=0.05)
    assert res.model.alpha_x_px == pytest.approx(601.3, abs=0.05)
    assert res.model.p[0] == pytest.approx(1e-3, rel=0.05)


def test_monte_carlo_seed_case3_small(truth, arc):
    """Section 3.6.3 at sigma = 5.2 px (seed: true RMSE 0.37 +- 0.11 px); 12 trials."""
    trials = run_trials(truth, arc, 5.2, 11, 12)
    s = summarize(trials, truth, 5.2)
    assert s["true_rmse_px"]["mean"] <= 0.45
    assert s["std_m_px"]["mean"] == pytest.approx(5.2 * np.sqrt(2), rel=0.05)
    assert abs(s["x0_px"]["bias_px"]) < 0.25 * 5.2


def test_wrong_handedness_is_reported(truth, arc):
    with pytest.raises(BadInputError, match="handedness"):
        calibrate(arc["x_px"], arc["y_px"], arc["zenith_deg"], arc["azimuth_deg"],
                  image_size=truth.image_size, mirrored=True)


def test_too_few_points():
    with pytest.raises(BadInputError, match="at least 12"):
        calibrate(np.ones(5), np.ones(5), np.ones(5), np.ones(5), image_size=(64, 64))


def test_outlier_rejection(truth, arc):
    rng = np.random.default_rng(9)
    x = arc["x_px"] + rng.normal(0, 0.5, arc["x_px"].size)
    y = arc["y_px"] + rng.normal(0, 0.5, arc["x_px"].size)
    bad = rng.choice(x.size, 60, replace=False)
    x[bad] += rng.uniform(30, 80, 60)  # clouds near the sun
    plain = calibrate(x, y, arc["zenith_deg"], arc["azimuth_deg"], image_size=(2048, 2048),
                      reject_outliers=None)
    robust = calibrate(x, y, arc["zenith_deg"], arc["azimuth_deg"], image_size=(2048, 2048),
                       reject_outliers=5.0)
    assert set(np.flatnonzero(~robust.used)) >= set(bad)
    t_plain = error_metrics(plain.predicted_x_px - arc["x_px"], plain.predicted_y_px - arc["y_px"])
    t_rob = error_metrics(robust.predicted_x_px - arc["x_px"],
                          robust.predicted_y_px - arc["y_px"])
    assert t_rob["rmse_px"] < 0.2 < t_plain["rmse_px"]


def test_hough_image_circle():
    yy, xx = np.mgrid[0:600, 0:800]
    img = ((xx - 410.0) ** 2 + (yy - 290.0) ** 2 < 250.0**2).astype(float) * 200.0
    img += np.random.default_rng(0).normal(0, 5, img.shape)
    cx, cy, r = hough_image_circle(img)
    assert abs(cx - 410) < 3 and abs(cy - 290) < 3 and abs(r - 250) < 4


def test_drift_check_flags_a_moved_camera(truth, arc):
    zen, az = arc["zenith_deg"], arc["azimuth_deg"]
    moved = truth.replace(rotation_deg=truth.rotation_deg + 0.5)
    x1, y1 = truth.project(zen, az)
    x2, y2 = moved.project(zen, az)
    x = np.r_[x1, x2]
    y = np.r_[y1, y2]
    labels = np.r_[np.full(zen.size, "day1"), np.full(zen.size, "day2")]
    with pytest.warns(DriftWarning):
        out = drift_check(truth, x, y, np.r_[zen, zen], np.r_[az, az], labels,
                          reference_rmse_px=0.5)
    assert out["drift"] and out["flagged"] == ["day2"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = drift_check(truth, x1, y1, zen, az, np.full(zen.size, "day1"),
                         reference_rmse_px=0.5)
    assert not ok["drift"]


# ----------------------------------------------------------------------------- real data
def _stanford_track(shared_data):
    """SKIPP'D sun centres (yuhao-nie/Cloud-dection-in-sky-images, MIT): (row, col) pairs."""
    d = shared_data / "sun-tracks"
    c = np.load(d / "csl_sun_center.npy")
    t = np.load(d / "csl_times.npy", allow_pickle=True)
    tu = pd.DatetimeIndex(t).tz_localize("America/Los_Angeles").tz_convert("UTC")
    days = np.array([str(v)[:10] for v in t])
    return tu, c[:, 1].astype(float), c[:, 0].astype(float), days


@pytest.mark.data
def test_real_stanford_track(shared_data):
    tu, x, y, days = _stanford_track(shared_data)
    zen, az = sun_position(tu, *STANFORD)
    res = calibrate(x, y, zen, az, image_size=(64, 64))
    plain = calibrate(x, y, zen, az, image_size=(64, 64), stages=1)
    # the issue: a plain equisolid model reaches about 0.67 px; integer rounding alone 0.41 px
    assert 0.60 < plain.rmse_px < 0.70
    assert 0.41 < res.rmse_px < 0.60
    # held-out day (2017-10-22, the last day; never used in tuning)
    tr = days != "2017-10-22"
    hold = {}
    for stages in (1, 3):
        fit = calibrate(x[tr], y[tr], zen[tr], az[tr], image_size=(64, 64), stages=stages)
        px, py = fit.model.project(zen[~tr], az[~tr])
        hold[stages] = error_metrics(px - x[~tr], py - y[~tr])["rmse_px"]
    # no over-fitting: the selected model predicts the unseen day at least as well as the
    # plain 8-parameter model
    assert hold[3] <= hold[1] and hold[3] < 0.9
    # the measurement error of eq. 3.19 is below the calibration error (seed Table 3.3)
    me = measurement_error(x, y, solar_hour_angle(tu, STANFORD[1]), days)
    assert me["std_m_px"] < res.std_px


def test_perspective_lens_and_its_field_angle():
    """The general model also covers a pinhole camera (eq. 3.8a) with fov below 90 deg."""
    m = CameraModel(projection="perspective", image_size=(1000, 1000), alpha_x_px=300.0,
                    alpha_y_px=300.0, skew=0.0, x0_px=500.0, y0_px=500.0, rotation_deg=10.0,
                    tilt_deg=20.0, tilt_azimuth_deg=180.0, fov_deg=70.0)
    site = {"latitude": 37.4, "longitude": -122.2, "altitude_m": 30.0}
    a = synthetic_arc(m, date="2017-06-01", step_s=300, site=site)
    res = calibrate(a["x_px"], a["y_px"], a["zenith_deg"], a["azimuth_deg"],
                    projection="perspective", image_size=(1000, 1000), fov_deg=70.0,
                    radius_px=300.0 * np.tan(np.radians(70.0)))
    assert res.rmse_px < 1e-3 and res.model.tilt_deg == pytest.approx(20.0, abs=1e-3)
    with pytest.raises(BadInputError, match="fov"):
        calibrate(a["x_px"], a["y_px"], a["zenith_deg"], a["azimuth_deg"],
                  projection="perspective", image_size=(1000, 1000))
