"""Noise of HDR composites against the shot-noise limit (seed section 2.5.6, fig. 2.11b).

The seed: "When combining exposures in an HDR composite, the shot noise present in an individual
pixel will depend on which exposures were compiled for that particular pixel, and the scaling
factor t_ref / t for each pixel"; eq. 2.7 sums the frames' shot noise in quadrature, and fig.
2.11b compares the measured RMS noise of HDR images (the pixel-by-pixel standard deviation over
repeated composites, binned by their mean) with that limit.

:func:`hdr_noise` composites each repeated bracket of a steady scene with the imaging chain's
:func:`skycast.imaging.hdr.composite_linear` (dark and flat references and the linear window of
the camera), folds the composites into a per-pixel mean and variance (Welford, one composite in
memory), and bins the standard deviation by the mean. The prediction per pixel is
:func:`skycast.imaging.hdr.composite_noise` for the measured gain, with read noise (the full
model) and without (the shot-noise limit of eq. 2.7); a flat reference f divides the signal,
so the prediction is made for ``L f`` and divided by ``f``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from skycast.characterise.stack import welford_update
from skycast.errors import BadInputError
from skycast.imaging.hdr import composite_linear, composite_noise

__all__ = ["HDRNoiseResult", "hdr_noise"]


@dataclass
class HDRNoiseResult:
    """Binned HDR noise (fig. 2.11b).

    Attributes
    ----------
    exposure_times_s : the bracket [s]
    n_repeats : composites folded in
    mean_counts : (B,) mean composite value per bin [counts at the longest exposure]
    std_counts : (B,) measured RMS noise per bin (square root of the mean variance) [counts]
    limit_counts : (B,) shot-noise limit (eq. 2.7) [counts]
    model_counts : (B,) shot plus read noise [counts]
    n_pixels : (B,) pixels per bin
    """

    exposure_times_s: tuple[float, ...]
    n_repeats: int
    mean_counts: np.ndarray
    std_counts: np.ndarray
    limit_counts: np.ndarray
    model_counts: np.ndarray
    n_pixels: np.ndarray

    def summary(self) -> dict:
        ok = self.n_pixels >= 100
        r_model = self.std_counts[ok] / self.model_counts[ok]
        r_limit = self.std_counts[ok] / self.limit_counts[ok]
        return {"hdr_noise_over_model_median": float(np.median(r_model)) if ok.any() else None,
                "hdr_noise_over_shot_limit_median": float(np.median(r_limit))
                if ok.any() else None,
                "hdr_noise_range_counts": [float(self.mean_counts[ok].min()),
                                           float(self.mean_counts[ok].max())] if ok.any()
                else None,
                "hdr_repeats": int(self.n_repeats)}


def hdr_noise(
    brackets: Iterable[tuple[str, np.ndarray]],
    exposure_times_s: Sequence[float],
    *,
    full_scale: float,
    gain_counts_per_e: float,
    read_noise_counts: float,
    window: Sequence[float] = (0.1, 0.9),
    dark=None,
    flat=None,
    bias_counts: float | None = None,
    n_bins: int = 64,
    method: str = "auto",
) -> HDRNoiseResult:
    """Measured noise of repeated HDR composites against eq. 2.7 (module docstring).

    Parameters
    ----------
    brackets : iterable of (source, (n, H, W) raw frames), shortest exposure first; two or more
    exposure_times_s : the bracket's integration times [s]
    full_scale : largest raw count
    gain_counts_per_e : measured gain K [counts e-1] (1 / gain_e_per_count)
    read_noise_counts : measured read noise [counts]
    window : linear window as fractions of full scale (the camera's ``linear_window``)
    dark, flat : references for :func:`~skycast.imaging.hdr.composite_linear`
    bias_counts : raw dark level for the window test of the prediction (default: the dark's
        mean, else 0)
    n_bins : log-spaced bins of the mean composite

    Raises
    ------
    BadInputError
        Fewer than two brackets, or brackets of another shape.
    """
    mean = m2 = None
    n = 0
    for src, frames in brackets:
        hdr, _ = composite_linear(frames, exposure_times_s, full_scale=full_scale, window=window,
                                  dark=dark, flat=flat)
        if mean is None:
            mean = np.zeros(hdr.shape, np.float64)
            m2 = np.zeros(hdr.shape, np.float64)
        elif hdr.shape != mean.shape:
            raise BadInputError(src, f"bracket is {hdr.shape[1]}x{hdr.shape[0]} px, the others "
                                f"{mean.shape[1]}x{mean.shape[0]}")
        n += 1
        welford_update(hdr, mean, m2, n, np.inf, method="numpy" if method == "auto" else method)
    if n < 2:
        raise BadInputError("hdr series", f"{n} bracket(s): the HDR noise needs two or more "
                            "repeats of a steady scene")
    var = m2 / (n - 1)
    b = float(np.mean(dark)) if bias_counts is None and dark is not None else (bias_counts or 0.0)
    f = np.ones_like(mean) if flat is None else np.asarray(flat, np.float64)
    model = composite_noise(mean * f, exposure_times_s, full_scale=full_scale, window=window,
                            bias_counts=b, gain_counts_per_e=gain_counts_per_e,
                            read_noise_counts=read_noise_counts) / f
    limit = composite_noise(mean * f, exposure_times_s, full_scale=full_scale, window=window,
                            bias_counts=b, gain_counts_per_e=gain_counts_per_e,
                            read_noise_counts=0.0) / f
    ok = np.isfinite(model) & np.isfinite(limit) & (mean > 1.0) & np.isfinite(var)
    edges = np.geomspace(max(1.0, float(mean[ok].min())), float(mean[ok].max()) * 1.0001,
                         n_bins + 1)
    k = np.searchsorted(edges, mean[ok]) - 1
    k = np.clip(k, 0, n_bins - 1)
    cnt = np.bincount(k, minlength=n_bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mm = np.bincount(k, weights=mean[ok], minlength=n_bins) / cnt
        sv = np.bincount(k, weights=var[ok], minlength=n_bins) / cnt
        lv = np.bincount(k, weights=limit[ok] ** 2, minlength=n_bins) / cnt
        mv = np.bincount(k, weights=model[ok] ** 2, minlength=n_bins) / cnt
    keep = cnt > 0
    return HDRNoiseResult(tuple(float(t) for t in exposure_times_s), n, mm[keep],
                          np.sqrt(sv[keep]), np.sqrt(lv[keep]), np.sqrt(mv[keep]),
                          cnt[keep].astype(np.int64))
