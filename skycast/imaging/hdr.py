"""High-dynamic-range composite of linear raw exposure brackets (seed section 2.5.5).

The algorithm of the seed (Urquhart 2014, sec. 2.5.5), applied to the raw colour-filter-array
frames before demosaicing:

1. keep, in each exposure, the pixels in the linear part of the photoresponse: raw counts
   between 10 % and 90 % of full scale (409 to 3686 counts of 4095, sec. 2.5.4);
2. map each kept value to the longest exposure with the linear model, eq. 2.6:
   :math:`c(t_{ref}) = (c(t) - a)\\, t_{ref} / t + a`;
3. average all kept values of a pixel.

Here the dark level ``a`` (eq. 2.3; a scalar bias, an (H, W) frame, or one frame per exposure)
is subtracted and *not* added back, so the composite is the dark-corrected signal at the longest
exposure time [counts] -- proportional to radiance -- and ``flat`` (a relative-gain map, eq. 2.2
with M = 1) is divided out before scaling.

Pixels with no exposure inside the window get a documented fallback and ``n_valid == 0``:

* if some exposure is not above the window's upper limit (a dark pixel, below 10 % even in the
  longest exposure), the longest such exposure's scaled value (the best signal-to-noise ratio);
* if every exposure is above the upper limit (the saturated sun disc), the *shortest* exposure's
  scaled value. This is a finite lower bound of the true radiance and is the brightest value
  the composite can hold, so the sun stays the brightest region of the image.

NaN in the output only arises from NaN in float references; raw integer frames have none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_exposure_times, check_raw_frames, check_window

__all__ = ["composite_linear", "window_counts", "composite_noise"]

try:  # numba is a declared dependency; the numpy path is the reference implementation
    import numba

    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    _HAVE_NUMBA = False


def window_counts(full_scale: float, window: Sequence[float] = (0.1, 0.9)) -> tuple[int, int]:
    """Inclusive raw-count limits of the linear window.

    ``floor(low * full_scale)`` and ``ceil(high * full_scale)``; for 12-bit data and the seed's
    10-90 % window this gives the seed's 409 and 3686 counts (sec. 2.5.5).
    """
    lo, hi = check_window(window)
    return int(math.floor(lo * full_scale + 1e-9)), int(math.ceil(hi * full_scale - 1e-9))


def _prepare_ref(ref, n: int, shape: tuple[int, int], name: str, default: float,
                 *, positive: bool = False) -> np.ndarray:
    """Validate a scalar, (H, W) or (n, H, W) reference, then broadcast it to (n, H, W).

    The checks run on the reference itself, not on the broadcast view (n times fewer values).
    """
    arr = np.float32(default) if ref is None else np.asarray(ref, dtype=np.float32)
    if arr.ndim == 0:
        pass
    elif arr.shape == shape:
        arr = arr[None]
    elif arr.shape != (n, *shape):
        raise BadInputError(
            name, f"shape {arr.shape} matches neither the frames {shape} nor ({n}, *{shape})"
        )
    lo, hi = float(np.min(arr)), float(np.max(arr))
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise BadInputError(name, "holds non-finite values")
    if positive and lo <= 0:
        raise BadInputError(name, "flat-field gains must be positive")
    return np.broadcast_to(arr, (n, *shape))


def _composite_numpy(frames, scale, lo, hi, dark, gain):
    n = frames.shape[0]
    acc = np.zeros(frames.shape[1:], np.float32)
    cnt = np.zeros(frames.shape[1:], np.uint8)
    fallback = np.empty(frames.shape[1:], np.float32)
    for k in range(n):
        c = frames[k]
        val = (c.astype(np.float32) - dark[k]) * (np.float32(scale[k]) / gain[k])
        ok = (c >= lo) & (c <= hi)
        acc += np.where(ok, val, np.float32(0))
        cnt += ok
        unsat = c <= hi
        if k == 0:
            fallback[:] = val  # shortest exposure: the saturated-everywhere fallback
        np.copyto(fallback, val, where=unsat)  # later (longer) unsaturated exposures win
    with np.errstate(invalid="ignore", divide="ignore"):
        hdr = np.where(cnt > 0, acc / np.maximum(cnt, 1), fallback).astype(np.float32)
    return hdr, cnt


if _HAVE_NUMBA:

    @numba.njit(parallel=True, cache=True, nogil=True)
    def _composite_kernel(frames, scale, lo, hi, dark, gain, hdr, cnt):  # pragma: no cover
        n, h, w = frames.shape
        for i in numba.prange(h):
            for j in range(w):
                acc = np.float32(0.0)
                m = 0
                fb = np.float32(0.0)
                for k in range(n):
                    c = frames[k, i, j]
                    v = (np.float32(c) - dark[k, i, j]) * (scale[k] / gain[k, i, j])
                    if c <= hi:
                        fb = v
                        if c >= lo:
                            acc += v
                            m += 1
                    elif k == 0:
                        fb = v
                if m > 0:
                    hdr[i, j] = acc / np.float32(m)
                else:
                    hdr[i, j] = fb
                cnt[i, j] = m


def composite_linear(
    frames,
    exposure_times_s,
    *,
    full_scale: float,
    window: Sequence[float] = (0.1, 0.9),
    dark=None,
    flat=None,
    method: str = "auto",
) -> tuple[np.ndarray, np.ndarray]:
    """HDR composite of a bracket of linear raw frames (seed sec. 2.5.5, eqs. 2.3, 2.6).

    Parameters
    ----------
    frames : (n, H, W) integer array [counts]
        Raw frames (a CFA mosaic or monochrome), shortest exposure first.
    exposure_times_s : sequence of n floats [s]
        Strictly increasing integration times.
    full_scale : float [counts]
        Largest raw count (4095 for 12-bit).
    window : (low, high) fractions of full scale
        Linear part of the photoresponse (seed: 0.1, 0.9 -> 409..3686 counts, inclusive).
    dark : None, scalar, (H, W) or (n, H, W) [counts]
        Dark frame(s) :math:`a_{ij}(t)` (eq. 2.3); None means no dark correction.
    flat : None, scalar, (H, W) or (n, H, W) [1]
        Relative gain (PRNU) map; the signal is divided by it (eq. 2.2 with M = 1).
    method : {'auto', 'numba', 'numpy'}
        'numba' runs one fused, multi-threaded pass; 'numpy' is the reference implementation.
        Both give the same result to float32 rounding.

    Returns
    -------
    hdr : (H, W) float32 [counts at the longest exposure, dark level removed]
    n_valid : (H, W) uint8
        Number of exposures averaged; 0 marks the fallbacks described in the module docstring.

    Raises
    ------
    BadInputError
        Wrong shapes, non-integer or negative frames, values above ``full_scale``, a number of
        exposure times different from the number of frames, or unsorted exposure times.

    References
    ----------
    Urquhart (2014), sections 2.5.4-2.5.5, eqs. 2.3 and 2.6.
    Debevec, P. E. and Malik, J. (1997), Recovering high dynamic range radiance maps from
    photographs, SIGGRAPH 97, doi:10.1145/258734.258884.
    """
    frames = check_raw_frames(frames, full_scale)
    t = check_exposure_times(exposure_times_s, frames.shape[0])
    lo, hi = window_counts(full_scale, window)
    n, h, w = frames.shape
    scale = (t[-1] / t).astype(np.float32)
    d = _prepare_ref(dark, n, (h, w), "dark", 0.0)
    g = _prepare_ref(flat, n, (h, w), "flat", 1.0, positive=True)
    if method == "auto":
        method = "numba" if _HAVE_NUMBA else "numpy"
    if method == "numba":
        if not _HAVE_NUMBA:  # pragma: no cover
            raise BadInputError("method", "method='numba' needs numba installed")
        hdr = np.empty((h, w), np.float32)
        cnt = np.empty((h, w), np.uint8)
        # limits as int64: a narrow frame dtype (uint8) must not wrap them
        _composite_kernel(frames, scale, np.int64(lo), np.int64(hi), d, g, hdr, cnt)
        return hdr, cnt
    if method == "numpy":
        return _composite_numpy(frames, scale, lo, hi, d, g)
    raise BadInputError("method", f"unknown method {method!r}; use 'auto', 'numba' or 'numpy'")


def composite_noise(
    hdr,
    exposure_times_s,
    *,
    full_scale: float,
    window: Sequence[float] = (0.1, 0.9),
    bias_counts: float = 0.0,
    gain_counts_per_e: float = 0.174,
    read_noise_counts: float = 0.0,
) -> np.ndarray:
    """Predicted RMS noise of HDR composite pixels [counts] (seed sec. 2.5.6, eq. 2.7).

    Shot noise of each averaged exposure is summed in quadrature as in eq. 2.7, here for the
    *mean* of the valid exposures. A pixel of composite value ``L`` (counts at the longest
    exposure ``t_ref``) holds ``L t_k / (g t_ref)`` electrons in exposure k; its scaled value
    ``(t_ref / t_k) s_k`` has variance ``(t_ref / t_k) g L + (t_ref / t_k)^2 r^2`` (shot plus
    read noise ``r``), and the mean of ``m`` valid exposures has the sum of those over ``m^2``.
    Exposure k counts as valid where its expected raw count ``L t_k / t_ref + bias`` lies inside
    the window, as the composite decides from the measured count.

    Parameters
    ----------
    hdr : (H, W) composite [counts]
    exposure_times_s : integration times of the bracket [s], shortest first
    full_scale, window : as for :func:`composite_linear`
    bias_counts : dark level added to the raw counts [counts] (seed: about 40)
    gain_counts_per_e : camera gain g [counts per electron] (seed: 0.174 for the USI)
    read_noise_counts : read noise [counts]

    Returns
    -------
    (H, W) float32 predicted standard deviation [counts]; NaN where no exposure is valid.
    """
    t = check_exposure_times(exposure_times_s, len(exposure_times_s))
    lo, hi = window_counts(full_scale, window)
    L = np.clip(np.asarray(hdr, np.float64), 0, None)
    ratio = t[-1] / t
    var = np.zeros(L.shape)
    m = np.zeros(L.shape)
    for k in range(t.size):
        raw = L / ratio[k] + bias_counts
        ok = (raw >= lo) & (raw <= hi)
        var += np.where(ok, ratio[k] * gain_counts_per_e * L + ratio[k] ** 2 * read_noise_counts**2, 0)
        m += ok
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(m > 0, np.sqrt(var) / m, np.nan).astype(np.float32)
