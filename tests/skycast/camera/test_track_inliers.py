"""Rejection of false suns before a fit (skycast.camera.track.track_inliers)."""

import numpy as np
import pandas as pd

from skycast.camera.model import CameraModel
from skycast.camera.solar import solar_day_labels, solar_hour_angle, sun_position
from skycast.camera.track import track_inliers

LAT, LON = 32.8801, -117.2340


def _track(n_days=2):
    cam = CameraModel.simple(projection="equisolid", image_size=(320, 320),
                             center_xy_px=(159.5, 159.5), radius_px=156.0, rotation_deg=2.0)
    t = pd.DatetimeIndex([], tz="UTC")
    for d in range(n_days):
        day = pd.date_range(f"2014-05-{12 + d}T13:00Z", f"2014-05-{13 + d}T02:00Z", freq="5min")
        t = t.append(day)
    zen, az = sun_position(t, LAT, LON, 120.0)
    up = zen < 80
    t, zen, az = t[up], zen[up], az[up]
    x, y = cam.project(zen, az)
    return t, np.asarray(x), np.asarray(y)


def test_runs_of_false_suns_are_rejected_and_true_ones_kept():
    t, x, y = _track()
    rng = np.random.default_rng(3)
    xm = x + rng.normal(0, 0.3, x.size)
    ym = y + rng.normal(0, 0.3, y.size)
    bad = np.zeros(x.size, bool)
    # runs of consecutive false detections 8-25 px off (bright cloud beside a hidden sun),
    # about 35 % of the points
    for start in range(5, x.size - 12, 20):
        bad[start: start + 7] = True
    off = rng.uniform(8, 25, bad.sum()) * np.exp(1j * rng.uniform(0, 2 * np.pi, bad.sum()))
    xm[bad] += off.real
    ym[bad] += off.imag
    keep = track_inliers(xm, ym, solar_hour_angle(t, LON), solar_day_labels(t, LON),
                         threshold_px=2.0)
    assert 0.3 < bad.mean() < 0.4
    assert not np.any(keep & bad)  # every false sun (>= 8 px off) is rejected
    assert keep[~bad].mean() > 0.98  # and almost every true one kept (noise 0.3 px)


def test_clean_track_is_kept_whole():
    t, x, y = _track(1)
    keep = track_inliers(x, y, solar_hour_angle(t, LON), solar_day_labels(t, LON))
    assert keep.all()


def test_short_days_and_nan_rows():
    t, x, y = _track(1)
    x = x.copy()
    x[3] = np.nan
    keep = track_inliers(x[:4], y[:4], np.arange(4.0), ["d"] * 4)
    assert keep.tolist() == [True, True, True, False]  # too few to judge: kept, NaN dropped
    assert track_inliers(x, y, solar_hour_angle(t, LON), ["d"] * x.size).sum() == x.size - 1


def test_hour_angle_continuous_across_utc_midnight():
    # San Diego afternoon runs past 00:00 UTC: one solar day, continuous hour angle
    t = pd.date_range("2014-05-12T22:00Z", "2014-05-13T02:00Z", freq="30min")
    h = solar_hour_angle(t, LON)
    assert np.all(np.diff(h) > 7.4) and np.all(np.diff(h) < 7.6)  # 15 deg/h
    assert len(set(solar_day_labels(t, LON))) == 1


def test_veiled_suns_within_the_cap_are_narrowed_out():
    """Detections a few px off (a veiled sun's glare centroid) pass a loose 7 px cap (the cap of a
    1748 px image) but not the narrowing to 3 noise sigmas of the kept points."""
    t, x, y = _track()
    rng = np.random.default_rng(5)
    xm = x + rng.normal(0, 0.4, x.size)
    ym = y + rng.normal(0, 0.4, y.size)
    veiled = rng.random(x.size) < 0.2
    off = rng.uniform(2.5, 6.0, veiled.sum()) * np.exp(1j * rng.uniform(0, 2 * np.pi,
                                                                         veiled.sum()))
    xm[veiled] += off.real
    ym[veiled] += off.imag
    ha, days = solar_hour_angle(t, LON), solar_day_labels(t, LON)
    cap_only = track_inliers(xm, ym, ha, days, threshold_px=7.0, noise_sigmas=None)
    keep = track_inliers(xm, ym, ha, days, threshold_px=7.0)
    assert cap_only[veiled].mean() > 0.9  # the cap alone keeps them
    assert keep[veiled].mean() < 0.1 and keep[~veiled].mean() > 0.95
    err = np.hypot(xm - x, ym - y)
    rms = {k: float(np.sqrt(np.mean(err[m] ** 2))) for k, m in
           (("cap", cap_only), ("narrowed", keep))}
    assert rms["narrowed"] < 0.7 < 1.5 < rms["cap"]  # px against the true track
    # the floor: a noiseless track is not narrowed below min_threshold_px
    assert track_inliers(x, y, ha, days, threshold_px=7.0).all()
