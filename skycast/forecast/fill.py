"""The clear-sky index of sky the images do not show (beyond the seed, section 6.2).

The seed fills what a camera cannot see with persistence: the ground point's sun line at the
valid time meets sky outside the map, behind the shadowband, or advected in from beyond the
view. At long horizons that is most of the sky (the clouds due at a target in 15 minutes at
7 m s-1 were 6 km upwind at issue), and persistence is then a poor guess: with the series'
autocorrelation ``r(h)`` at lag ``h`` its mean square error is ``2 (1 - r(h)) var``, larger
than the ``var`` of the window mean as soon as ``r(h) < 1/2``.

The ``blend`` fill is the minimum-mean-square-error linear predictor of the measured series
from its own past (the one-lag form of optimal interpolation; Box, Jenkins and Reinsel, section
5.2)::

    kt_fill(h) = kt_mean + r(h) (kt_now - kt_mean)

with ``kt_now`` the persistence value (the last 60 s), ``kt_mean`` the mean of the last two
hours (the window of the kt modes, section 6.4) and ``r(h)`` the autocorrelation of the
measured clear-sky index over that window, clipped to [0, 1]. ``r = 1`` is the seed's
persistence, ``r = 0`` the window mean. Only measurements at or before the issue time are used.

The autocorrelation is that of the site's series (the mean over the measured targets), on bins
of ``step_s`` ending at or before the issue time; with fewer than ``min_pairs`` pairs at a lag,
or a series without variance (a clear or a uniformly overcast window), ``r = 1``.

References
----------
Box, G. E. P., Jenkins, G. M., Reinsel, G. C. (2008). Time Series Analysis: Forecasting and
Control, 4th ed., Wiley, section 5.2. doi:10.1002/9781118619193
Urquhart, B. (2014), section 6.2 (the fill of unknown sky) and 6.4 (the two-hour window).
"""

from __future__ import annotations

import warnings

import numpy as np

from skycast.errors import BadInputError

__all__ = ["FILL_METHODS", "lag_autocorrelation", "unknown_fill_kt"]

FILL_METHODS = ("blend", "persistence")


def _site_series(times_ns: np.ndarray, kt: np.ndarray, step_s: float):
    """Bin means of the site's kt: bin ``b`` holds the times in ``(b step, (b + 1) step]``."""
    k = np.asarray(kt, float)
    if k.ndim == 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # times without any measurement
            k = np.nanmean(k, axis=1)
    step_ns = int(round(step_s * 1e9))
    b = (np.asarray(times_ns, np.int64) - 1) // step_ns
    ok = np.isfinite(k)
    b, k = b[ok], k[ok]
    if b.size == 0:
        return 0, np.zeros(0), step_ns
    b0 = int(b.min())
    n = int(b.max()) - b0 + 1
    s = np.bincount(b - b0, weights=k, minlength=n)
    c = np.bincount(b - b0, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = np.where(c > 0, s / np.maximum(c, 1), np.nan)
    return b0, x, step_ns


def _prefix(x: np.ndarray) -> np.ndarray:
    """Prefix sums with a leading 0: ``sum(x[i:j]) == out[j] - out[i]``."""
    return np.concatenate([[0], np.cumsum(x)])


def lag_autocorrelation(times_ns, kt, issue_times_ns, lags_s, *, window_s: float = 7200.0,
                        step_s: float = 30.0, min_pairs: int = 20) -> np.ndarray:
    """Autocorrelation of the measured clear-sky index at each lag, over each issue's window.

    Parameters
    ----------
    times_ns : array_like of int64, shape (n,)
        Measurement times [ns since the epoch, UTC], increasing.
    kt : array_like, shape (n,) or (n, T)
        Measured clear-sky index [-]; NaN missing. Columns are averaged (the site's series).
    issue_times_ns : array_like of int64, shape (p,)
    lags_s : array_like, shape (q,)
        Lags [s] (the horizons), rounded to whole bins of ``step_s``.
    window_s : float
        Window before each issue time [s] (two hours).
    step_s : float
        Bin width [s] of the series.
    min_pairs : int
        Fewer bin pairs than this at a lag gives ``r = 1`` (persistence).

    Returns
    -------
    ndarray, shape (p, q)
        ``r`` in [0, 1] (module docstring).
    """
    it = np.asarray(issue_times_ns, np.int64)
    lags = np.atleast_1d(np.asarray(lags_s, float))
    if window_s <= 0 or step_s <= 0:
        raise BadInputError("unknown_fill", "window_s and step_s must be positive")
    b0, x, step_ns = _site_series(np.asarray(times_ns, np.int64), kt, step_s)
    out = np.ones((it.size, lags.size))
    if x.size == 0:
        return out
    n = x.size
    ok = np.isfinite(x)
    xv = np.where(ok, x, 0.0)
    # prefix sums over bins: count, sum, sum of squares
    c1, s1, s2 = _prefix(ok), _prefix(xv), _prefix(xv * xv)
    # the last bin ending at or before the issue (inclusive): bin b ends at (b + 1) step, so
    # b = floor(issue / step) - 1; the bin holding an unaligned issue ends after it and is out
    hi = it // step_ns - 1 - b0
    lo = hi - int(round(window_s * 1e9 / step_ns)) + 1
    hi_c = np.clip(hi + 1, 0, n)           # exclusive end in bin indices
    lo_c = np.clip(lo, 0, n)
    cnt = c1[hi_c] - c1[lo_c]
    tot = s1[hi_c] - s1[lo_c]
    with np.errstate(invalid="ignore", divide="ignore"):
        m = tot / cnt
        var = (s2[hi_c] - s2[lo_c]) - cnt * m * m   # sum of squared deviations
    L = np.rint(lags * 1e9 / step_ns).astype(np.int64)
    for k, lag in enumerate(L):
        if not 0 < lag < n:
            continue
        pair = ok[:-lag] & ok[lag:]
        a, b = np.where(pair, xv[:-lag], 0.0), np.where(pair, xv[lag:], 0.0)
        p_c, p_ab, p_a, p_b = _prefix(pair), _prefix(a * b), _prefix(a), _prefix(b)
        # pairs (j, j + lag) with lo <= j and j + lag <= hi
        j1 = np.clip(hi - lag + 1, 0, n - lag)
        j0 = np.clip(lo, 0, n - lag)
        j1 = np.maximum(j1, j0)
        npair = p_c[j1] - p_c[j0]
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = (p_ab[j1] - p_ab[j0]) - m * (p_a[j1] - p_a[j0]) - m * (p_b[j1] - p_b[j0]) \
                + npair * m * m
            # the standard estimator: lag-covariance over the window's variance, both per pair
            r = (cov / npair) / (var / cnt)
        good = (npair >= min_pairs) & np.isfinite(r) & (var > 1e-12 * np.maximum(cnt, 1))
        out[:, k] = np.where(good, np.clip(r, 0.0, 1.0), 1.0)
    return out


def unknown_fill_kt(method: str, persistence_kt: np.ndarray, mean_kt: np.ndarray,
                    r: np.ndarray) -> np.ndarray:
    """The clear-sky index of unknown sky per issue, horizon and target (module docstring).

    Parameters
    ----------
    method : {"blend", "persistence"}
    persistence_kt, mean_kt : ndarray (p, T)
        The last 60 s and the last two hours of measured kt [-] (NaN: none).
    r : ndarray (p, q)
        :func:`lag_autocorrelation` at the horizons.

    Returns
    -------
    ndarray (p, q, T)
    """
    pers = np.asarray(persistence_kt, float)
    if method == "persistence":
        return np.broadcast_to(pers[:, None, :], (pers.shape[0], r.shape[1], pers.shape[1]))
    if method != "blend":
        raise BadInputError("unknown_fill", f"unknown fill {method!r}; use one of "
                            f"{', '.join(FILL_METHODS)}")
    mean = np.where(np.isfinite(mean_kt), mean_kt, pers)
    return mean[:, None, :] + r[:, :, None] * (pers - mean)[:, None, :]
