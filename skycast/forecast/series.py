"""Window means of irregular measurement series (the averaging the seed applies to 1 Hz data).

Section 6.5.2.1 compares forecasts with "a 30 s average of power output data centered on the
image capture time" and builds persistence from the measurements "averaged for 1 min prior to
forecast issue"; :func:`window_mean` computes both (``align="centred"`` and ``"trailing"``) for
any cadence, ignoring NaN samples.
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.times import to_ns

__all__ = ["window_mean", "times_ns", "as_ns"]


def times_ns(times, *, source: str = "times") -> np.ndarray:
    """UTC nanoseconds (int64, shape (n,)) through :func:`skycast.times.to_ns`.

    ``numpy.datetime64`` arrays (xarray coordinates) are UTC by the convention of stored data
    (CONVENTIONS.md, "Time"); every other input must be timezone-aware.
    """
    arr = np.asarray(times)
    if np.issubdtype(arr.dtype, np.datetime64):
        return to_ns(arr.ravel(), source=source, timezone="UTC")
    return to_ns(times, source=source)


def as_ns(times, *, source: str = "times") -> np.ndarray:
    """UTC nanoseconds (int64, shape (n,)): integers are taken as nanoseconds already, anything
    else goes through :func:`times_ns`."""
    a = np.asarray(times)
    if a.dtype.kind in "iu":
        return a.astype(np.int64).ravel()
    return times_ns(times, source=source)


def window_mean(times, values, at_times, *, window_s: float, align: str = "trailing",
                min_samples: int = 1) -> np.ndarray:
    """Mean of the finite samples in a window around each time of ``at_times``.

    Parameters
    ----------
    times : array_like of datetimes, shape (n,)
        Sample times, strictly increasing (tz-aware, or datetime64 meaning UTC).
    values : array_like, shape (n,) or (n, m)
        Samples; NaN samples are left out of the mean.
    at_times : array_like of datetimes, shape (p,)
        Window reference times.
    window_s : float
        Window length [s].
    align : {"trailing", "centred"}
        ``trailing``: the window ``(t - window_s, t]`` (the last ``window_s`` up to and
        including ``t``, persistence of section 6.5.2.1). ``centred``: ``[t - window_s / 2,
        t + window_s / 2)`` (the verification average of section 6.5.2.1).
    min_samples : int
        Windows with fewer finite samples give NaN.

    Returns
    -------
    ndarray, shape (p,) or (p, m)
        Window means (NaN where there are too few samples).

    Raises
    ------
    BadInputError
        Times not strictly increasing, or a shape mismatch.
    ValueError
        Unknown ``align`` or a window that is not positive.
    """
    if align not in ("trailing", "centred"):
        raise ValueError(f"align must be 'trailing' or 'centred', got {align!r}")
    if not window_s > 0:
        raise ValueError(f"window_s must be positive, got {window_s!r}")
    t = times_ns(times)
    v = np.asarray(values, dtype="float64")
    if v.shape[0] != t.size:
        raise BadInputError("values", f"{v.shape[0]} samples for {t.size} times")
    if (np.diff(t) <= 0).any():
        i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise BadInputError("times", f"times are not strictly increasing at sample {i}")
    at = times_ns(at_times, source="at_times")
    w = int(round(window_s * 1e9))
    if align == "trailing":
        lo = np.searchsorted(t, at - w, side="right")
        hi = np.searchsorted(t, at, side="right")
    else:
        lo = np.searchsorted(t, at - w // 2, side="left")
        hi = np.searchsorted(t, at + (w - w // 2), side="left")
    fin = np.isfinite(v)
    zero = np.zeros((1,) + v.shape[1:])
    cs = np.concatenate([zero, np.cumsum(np.where(fin, v, 0.0), axis=0)])
    cn = np.concatenate([zero, np.cumsum(fin, axis=0)])
    s = cs[hi] - cs[lo]
    c = cn[hi] - cn[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = s / c
    out[c < max(1, min_samples)] = np.nan
    return out
