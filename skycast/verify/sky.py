"""Sky conditions for splitting verification: clear, partly cloudy, overcast.

The seed reports forecast skill separately for clear, partly cloudy and overcast conditions
(section 6.5.2.2, table 6.3) and restricts its binary nowcast statistics to images with a cloud
fraction ``0.2 <= cf <= 0.8`` "to ensure that the results are not biased by nearly cloud free or
overcast conditions" (section 6.3.1, table 6.2). skycast takes those two bounds as the
definition of the three conditions, applied to the cloud fraction at issue time:

==================  ========================  ====
condition           cloud fraction cf [-]     code
==================  ========================  ====
clear               cf < 0.2                  0
partly cloudy       0.2 <= cf <= 0.8          1
overcast            cf > 0.8                  2
unclassified        cf missing (NaN)          255
==================  ========================  ====

``cf`` is the camera's cloud fraction (fraction of hemispheric solid angle, as in table 6.2).
Where no camera is available, :func:`cloud_fraction_from_kt` gives a measurement proxy: the
fraction of the trailing window's clear-sky index at or below 0.7, the seed's threshold between
cloudy and clear measurements (table 6.2: "cloudy conditions (kt <= 0.7)").
"""

from __future__ import annotations

import numpy as np

__all__ = ["CLEAR", "PARTLY_CLOUDY", "OVERCAST", "UNCLASSIFIED", "CONDITION_NAMES",
           "sky_condition_from_cloud_fraction", "cloud_fraction_from_kt"]

CLEAR, PARTLY_CLOUDY, OVERCAST, UNCLASSIFIED = 0, 1, 2, 255
CONDITION_NAMES = {CLEAR: "clear", PARTLY_CLOUDY: "partly_cloudy", OVERCAST: "overcast",
                   UNCLASSIFIED: "unclassified"}


def sky_condition_from_cloud_fraction(cloud_fraction, *, clear_max: float = 0.2,
                                      overcast_min: float = 0.8) -> np.ndarray:
    """Sky condition codes (module table) from cloud fractions.

    Parameters
    ----------
    cloud_fraction : array_like, shape (n,)
        Cloud fraction [-] in 0..1; NaN is unclassified.
    clear_max, overcast_min : float
        Bounds of the partly cloudy range (section 6.3.1: 0.2 and 0.8).

    Returns
    -------
    ndarray of uint8, shape (n,)
        0 clear, 1 partly cloudy, 2 overcast, 255 unclassified.

    Raises
    ------
    ValueError
        Cloud fractions outside 0..1.
    """
    cf = np.asarray(cloud_fraction, dtype="float64")
    fin = np.isfinite(cf)
    if ((cf[fin] < 0) | (cf[fin] > 1)).any():
        bad = cf[fin][(cf[fin] < 0) | (cf[fin] > 1)][0]
        raise ValueError(f"cloud fraction {bad!r} outside 0..1")
    out = np.full(cf.shape, UNCLASSIFIED, dtype="uint8")
    out[fin & (cf < clear_max)] = CLEAR
    out[fin & (cf >= clear_max) & (cf <= overcast_min)] = PARTLY_CLOUDY
    out[fin & (cf > overcast_min)] = OVERCAST
    return out


def cloud_fraction_from_kt(times, kt, at_times, *, window_s: float = 7200.0,
                           cloudy_kt: float = 0.7, min_samples: int = 1) -> np.ndarray:
    """Fraction of the trailing window's clear-sky index at or below ``cloudy_kt``.

    A measurement-only stand-in for the camera cloud fraction when classifying sky conditions.

    Parameters
    ----------
    times : array_like of datetimes, shape (n,)
        Measurement times (tz-aware, or datetime64 meaning UTC), increasing.
    kt : array_like, shape (n,)
        Measured clear-sky index [-]; NaN samples are ignored.
    at_times : array_like of datetimes, shape (m,)
        Where to evaluate (the window is ``(t - window_s, t]``).
    window_s : float
        Window length [s] (the seed's two hours of recent observations, section 6.4).
    cloudy_kt : float
        Cloudy threshold (table 6.2: kt <= 0.7 is cloudy).
    min_samples : int
        Fewer finite samples in a window give NaN (unclassified).

    Returns
    -------
    ndarray, shape (m,)
        Cloudy fraction [-] or NaN.
    """
    from skycast.forecast.series import window_mean

    k = np.asarray(kt, dtype="float64")
    cloudy = np.where(np.isfinite(k), (k <= cloudy_kt).astype("float64"), np.nan)
    return window_mean(times, cloudy, at_times, window_s=window_s, align="trailing",
                       min_samples=min_samples)
