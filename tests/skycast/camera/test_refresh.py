"""The recalibration rule of the nightly run (skycast.camera.refresh, seed section 3.6.4)."""

import numpy as np
import pandas as pd

from skycast.camera.model import CameraModel
from skycast.camera.refresh import recalibration_due
from skycast.camera.solar import sun_position

LAT, LON, ALT = 32.88, -117.23, 120.0
DAY = "2024-05-01"
START = pd.Timestamp("2024-05-01T07:49")  # the solar day's start at LON (UTC)


def _track(model: CameraModel, shift_px: float = 0.0):
    t = pd.date_range("2024-05-01T15:00Z", "2024-05-02T01:00Z", freq="10min")
    zen, az = sun_position(t, LAT, LON, ALT)
    x, y = model.project(zen, az)
    return t, x + shift_px, y


def _model():
    return CameraModel.simple(projection="equisolid", image_size=(320, 320),
                              center_xy_px=(160.0, 160.0), radius_px=150.0, rotation_deg=2.0)


def test_no_calibration_and_old_calibration_are_due():
    assert recalibration_due(DAY, START, refresh_days=30) == "no calibration stored"
    why = recalibration_due(DAY, START, newest_valid_from="2024-03-01T00:00Z", refresh_days=30)
    assert why is not None and why.startswith("newest calibration 61.3 d old")


def test_drift_of_the_stored_model_on_the_days_sun_track():
    m = _model()
    kw = {"newest_valid_from": "2024-04-20T00:00Z", "refresh_days": 30, "model": m,
          "reference_rmse_px": 0.3, "latitude": LAT, "longitude": LON, "altitude_m": ALT,
          "image_size": (320, 320)}
    t, x, y = _track(m)
    assert recalibration_due(DAY, START, sun_times=t, sun_x_px=x, sun_y_px=y, **kw) is None
    t, x, y = _track(m, shift_px=3.0)  # the camera moved: 3 px on every detection
    why = recalibration_due(DAY, START, sun_times=t, sun_x_px=x, sun_y_px=y, **kw)
    assert why is not None and why.startswith("drift: day RMSE 3.00 px against 0.30 px")
    # the same detections without the drift check, or too few of them: not due
    assert recalibration_due(DAY, START, sun_times=t, sun_x_px=x, sun_y_px=y,
                             **{**kw, "refresh_days": 30}, drift_check=False) is None
    assert recalibration_due(DAY, START, sun_times=t[:3], sun_x_px=x[:3], sun_y_px=y[:3],
                             **kw) is None
    # a reference RMSE unknown (NaN): no drift verdict
    assert recalibration_due(DAY, START, sun_times=t, sun_x_px=x, sun_y_px=y,
                             **{**kw, "reference_rmse_px": np.nan}) is None
