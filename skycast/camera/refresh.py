"""When the nightly run refits a camera's calibration (seed section 3.6.4).

A calibration is refitted when none is stored, when the newest one's validity start is
``refresh_days`` or more before the day, or when the stored model drifts: the eq. 3.25a RMSE
of its sun pixels against the day's sun detections (screened like a fit, off-track false suns
from bright cloud removed) exceeds twice the RMSE it had at calibration and that RMSE by at
least 0.5 px (:func:`skycast.camera.track.drift_check`). Fewer than
:data:`skycast.camera.track.MIN_TRACK_POINTS` detections (or inliers) say nothing about drift.

References
----------
Urquhart, B. (2014). Development of a sky imaging system for short-term solar power forecasting.
PhD dissertation, UC San Diego, section 3.6.4.
"""

from __future__ import annotations

import warnings

import numpy as np

from skycast.camera.model import CameraModel
from skycast.times import to_utc, to_utc_timestamp

__all__ = ["recalibration_due"]


def recalibration_due(day: str, day_start, *, newest_valid_from=None, refresh_days: float,
                      drift_check: bool = True, model: CameraModel | None = None,
                      reference_rmse_px: float | None = None, sun_times=None, sun_x_px=None,
                      sun_y_px=None, latitude: float = 0.0, longitude: float = 0.0,
                      altitude_m: float = 0.0,
                      image_size: tuple[int, int] | None = None) -> str | None:
    """Why the calibration of a camera is due on solar day ``day`` (None: it is current).

    Parameters
    ----------
    day : str
        The solar day label (``YYYY-MM-DD``, :func:`skycast.camera.solar.solar_day_labels`).
    day_start : timestamp
        Start of the solar day (naive = UTC).
    newest_valid_from : timestamp, optional
        Validity start of the newest stored calibration; None: none is stored.
    refresh_days : float
        Refit when the newest calibration is at least this many days old [d].
    drift_check : bool
        Check the stored ``model`` against the day's sun detections.
    model : CameraModel, optional
        The calibration valid at the last detection (needed for the drift check).
    reference_rmse_px : float, optional
        The model's RMSE at calibration [px]; NaN or None skips the drift check.
    sun_times, sun_x_px, sun_y_px : array-like, optional
        The day's sun detections: UTC times and pixel (x, y) = (column, row) [px].
    latitude, longitude, altitude_m : float
        Site position [deg, deg east, m].
    image_size : (width, height), optional
        Image size [px] (the track screening's threshold).

    Returns
    -------
    str or None
        ``"no calibration stored"``, ``"newest calibration N d old (refresh after R)"``,
        ``"drift: day RMSE X px against Y px at calibration"`` or None.
    """
    from skycast.camera.solar import solar_day_labels, sun_position
    from skycast.camera.track import (
        MIN_TRACK_POINTS,
        DriftWarning,
        daily_track_inliers,
    )
    from skycast.camera.track import drift_check as _drift_check

    if newest_valid_from is None:
        return "no calibration stored"
    age = (to_utc_timestamp(day_start, source="day start", timezone="UTC")
           - to_utc_timestamp(newest_valid_from, source="valid_from", timezone="UTC"))
    age_d = age.total_seconds() / 86400.0
    if age_d >= refresh_days:
        return f"newest calibration {age_d:.1f} d old (refresh after {refresh_days})"
    n = 0 if sun_times is None else len(sun_times)
    if not drift_check or model is None or n < MIN_TRACK_POINTS or image_size is None:
        return None
    ref = np.nan if reference_rmse_px is None else float(reference_rmse_px)
    if not np.isfinite(ref):
        return None
    t = to_utc(list(sun_times), source="sun times", timezone="UTC")
    x = np.asarray(sun_x_px, float)
    y = np.asarray(sun_y_px, float)
    # the fit's own screening: false suns (bright cloud) off the smooth daily track say
    # nothing about the camera (seed 3.6.4 checks on clear-day detections)
    on = daily_track_inliers(x, y, t, longitude, image_size)
    if on.sum() < MIN_TRACK_POINTS:
        return None
    t, x, y = t[on], x[on], y[on]
    zen, az = sun_position(t, latitude, longitude, altitude_m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DriftWarning)
        dc = _drift_check(model, x, y, zen, az, solar_day_labels(t, longitude),
                          reference_rmse_px=ref, warn=False)
    if dc["drift"] and day in dc["days"]:
        return f"drift: day RMSE {dc['days'][day]:.2f} px against {ref:.2f} px at calibration"
    if dc["drift"]:
        return "drift: " + ", ".join(f"{d} RMSE {r:.2f} px" for d, r in dc["days"].items()) + \
            f" against {ref:.2f} px at calibration"
    return None
