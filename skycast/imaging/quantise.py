"""Noise-bounded storage of HDR codes: drop the bits that lie below the shot noise (eq. 2.7).

A stored HDR pixel carries shot and read noise (seed section 2.5.6, eq. 2.7). Its lowest code
bits are noise, and they are what keeps a lossless codec from compressing the image (about
10 MB per 1748 px image in the archive, ``bench/storage_cost.py``). :func:`quantise_to_noise`
rounds every code to a multiple of a power of two ``s`` no larger than ``noise_fraction`` times
the pixel's predicted noise, so that

    |stored - lossless| <= s / 2 <= noise_fraction * sigma_pixel / 2      (every pixel)

and the added error has an RMS of at most ``s / sqrt(12) <= 0.29 noise_fraction sigma_pixel``
(for ``noise_fraction = 1``: at most half the noise per pixel, +8 % of the noise variance).
The codes keep their meaning (``radiance = code * scale_factor``): every reader decodes them as
before; zero low bit planes are what the archive's bit-shuffling codec then compresses.

The pixel noise :func:`pixel_noise_counts` is the model of :func:`skycast.imaging.hdr.
composite_noise` (the mean of the valid exposures, shot plus read noise) evaluated at the
stored value, times the reduction of bilinear demosaicing (a channel interpolated from two
neighbours carries 1/sqrt(2) of their noise, from four 1/2; seed section 2.5.7) and of any block
averaging to a reduced archive (1 / the linear reduction). Flat-field division (within a few
per cent of 1) and the colour-correction matrix are ignored: the model is stated for the
uncorrected USI chain. Where no exposure lies in the linear window (the saturated sun, pixels
below the window) the longest exposure's own noise ``sqrt(g L + r^2)`` is used.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging.encode import FILL_VALUE, MAX_CODE
from skycast.imaging.hdr import composite_noise

__all__ = ["DEMOSAIC_FACTORS", "demosaic_noise_class", "demosaic_noise_factor",
           "pixel_noise_counts", "code_noise_counts", "noise_steps", "noise_bounded_steps",
           "quantise_to_steps", "quantise_to_noise"]

_SITES = {"RGGB": "RGGB", "BGGR": "BGGR", "GRBG": "GRBG", "GBRG": "GBRG"}


DEMOSAIC_FACTORS = np.array([1.0, 2 ** -0.5, 0.5], np.float32)
"""Noise of a bilinearly demosaiced value relative to a raw pixel's: measured (class 0), the
mean of two neighbours (class 1), of four (class 2)."""


def demosaic_noise_class(shape: tuple[int, int], bayer_pattern: str) -> np.ndarray:
    """Class (index into :data:`DEMOSAIC_FACTORS`) of each channel of each pixel after bilinear
    demosaicing of ``bayer_pattern`` (section 2.5.7): (H, W, 3) uint8."""
    if bayer_pattern not in _SITES:
        raise BadInputError("bayer_pattern", f"{bayer_pattern!r}: use one of {sorted(_SITES)}")
    tile = np.empty((2, 2, 3), np.uint8)
    for k, colour in enumerate(bayer_pattern):
        y, x = divmod(k, 2)
        tile[y, x, 1] = 0 if colour == "G" else 2  # G: measured, or four neighbours
        for band, c, other in ((0, "R", "B"), (2, "B", "R")):
            tile[y, x, band] = 0 if colour == c else (2 if colour == other else 1)
    h, w = shape
    return np.tile(tile, ((h + 1) // 2, (w + 1) // 2, 1))[:h, :w]


def demosaic_noise_factor(shape: tuple[int, int], bayer_pattern: str) -> np.ndarray:
    """Noise of each bilinearly demosaiced channel relative to a raw pixel's (section 2.5.7).

    Parameters
    ----------
    shape : (H, W) of the image [px]
    bayer_pattern : {'RGGB', 'BGGR', 'GRBG', 'GBRG'}, colours of the top-left 2x2 tile

    Returns
    -------
    (H, W, 3) float32: 1 where the channel was measured, 1/sqrt(2) where it is the mean of two
    neighbours, 1/2 where it is the mean of four (independent neighbour noise).
    """
    return DEMOSAIC_FACTORS[demosaic_noise_class(shape, bayer_pattern)]


def pixel_noise_counts(radiance, exposure_times_s: Sequence[float], *, full_scale: float,
                       window: Sequence[float] = (0.1, 0.9), bias_counts: float = 40.0,
                       gain_counts_per_e: float = 0.174, read_noise_counts: float = 3.6,
                       bayer_pattern: str | None = "RGGB",
                       reduction: float = 1.0) -> np.ndarray:
    """Predicted noise of each stored HDR pixel [counts] (module docstring; eq. 2.7).

    Parameters
    ----------
    radiance : (H, W, 3) float, HDR composite [counts at the longest exposure]
    exposure_times_s : bracket [s], shortest first
    full_scale, window, bias_counts, gain_counts_per_e, read_noise_counts
        As for :func:`skycast.imaging.hdr.composite_noise` (seed: 4095, (0.1, 0.9), about 40
        counts, 0.174 counts per electron, 3.6 counts).
    bayer_pattern : CFA of the raw frames; None: no demosaicing factor
    reduction : linear block-averaging factor of a reduced archive (native / stored size, >= 1)

    Returns
    -------
    (H, W, 3) float32 standard deviation [counts]; NaN where the radiance is NaN.
    """
    x = np.asarray(radiance, np.float32)
    if x.ndim != 3 or x.shape[2] != 3:
        raise BadInputError("radiance", f"shape {x.shape}: expected (H, W, 3)")
    if not reduction >= 1.0:
        raise BadInputError("reduction", f"{reduction}: must be >= 1 (native / stored size)")
    h, w, _ = x.shape
    sig = composite_noise(x.reshape(h, w * 3), exposure_times_s, full_scale=full_scale,
                          window=window, bias_counts=bias_counts,
                          gain_counts_per_e=gain_counts_per_e,
                          read_noise_counts=read_noise_counts).reshape(h, w, 3)
    longest = np.sqrt(gain_counts_per_e * np.clip(x, 0, None) + read_noise_counts ** 2)
    sig = np.where(np.isfinite(sig), sig, longest).astype(np.float32)
    if bayer_pattern is not None:
        # a reduced image mixes measured and interpolated sites: take the smallest factor
        fac = (demosaic_noise_factor((h, w), bayer_pattern) if reduction == 1.0
               else np.float32(0.5))
        sig = sig * fac
    sig = sig / np.float32(reduction)
    sig[~np.isfinite(x)] = np.nan
    return sig


def code_noise_counts(scale_factor: float, exposure_times_s: Sequence[float], *,
                      full_scale: float, window: Sequence[float] = (0.1, 0.9),
                      bias_counts: float = 40.0, gain_counts_per_e: float = 0.174,
                      read_noise_counts: float = 3.6) -> np.ndarray:
    """The composite's noise (before demosaicing) of every uint16 code: a lookup table.

    The noise of eq. 2.7 depends on a pixel's value only, so one evaluation per code
    (``code * scale_factor`` [counts]) serves every pixel of an image.

    Returns
    -------
    (65536,) float32 [counts]: entry c is the smallest of :func:`pixel_noise_counts`'s
    composite noise (without the demosaic and reduction factors) at codes c - 1, c and c + 1
    times ``scale_factor``, so that a bound stated against it holds against the noise of the
    unrounded radiance too; NaN at ``FILL_VALUE``.
    """
    levels = (np.arange(65536, dtype=np.float32) * np.float32(scale_factor))[None, :]
    sig = composite_noise(levels, exposure_times_s, full_scale=full_scale, window=window,
                          bias_counts=bias_counts, gain_counts_per_e=gain_counts_per_e,
                          read_noise_counts=read_noise_counts)[0]
    longest = np.sqrt(gain_counts_per_e * levels[0] + read_noise_counts ** 2)
    sig = np.where(np.isfinite(sig), sig, longest).astype(np.float32)
    # the smallest of the neighbouring codes: the noise model steps where an exposure enters
    # or leaves the window, and the unrounded radiance lies within half a code of its code
    sig[1:-1] = np.minimum(np.minimum(sig[:-2], sig[1:-1]), sig[2:])
    sig[FILL_VALUE] = np.nan
    return sig


def noise_steps(noise_codes, *, noise_fraction: float = 1.0) -> np.ndarray:
    """Largest power-of-two step [codes] at most ``noise_fraction * noise`` (1 where the noise
    is below one code or unknown).

    Parameters
    ----------
    noise_codes : array, pixel noise in code units (noise [counts] / scale_factor)
    noise_fraction : the step's bound as a fraction of the noise (0 < f <= 2)

    Returns
    -------
    uint16 array like ``noise_codes``: 1, 2, 4, ... up to 2**15
    """
    if not 0 < noise_fraction <= 2:
        raise BadInputError("noise_fraction", f"{noise_fraction}: must be in (0, 2]")
    s = np.nan_to_num(np.asarray(noise_codes, np.float64) * noise_fraction, nan=1.0)
    n = np.floor(np.log2(np.clip(s, 1.0, 2.0 ** 15))).astype(np.int64)
    return np.left_shift(1, n).astype(np.uint16)


def quantise_to_steps(codes, steps) -> np.ndarray:
    """Round uint16 codes to the nearest multiple (ties up) of their power-of-two ``steps``;
    ``FILL_VALUE`` and codes whose rounding would pass ``MAX_CODE`` are kept."""
    c = np.asarray(codes)
    if c.dtype != np.uint16:
        raise BadInputError("codes", f"dtype {c.dtype}: expected uint16")
    s = np.asarray(steps, np.uint32)
    ci = c.astype(np.uint32)
    q = (ci + (s >> 1)) & ~(s - 1)
    keep = (q > MAX_CODE) | (c == FILL_VALUE)
    return np.where(keep, ci, q).astype(np.uint16)


def quantise_to_noise(codes, scale_factor: float, noise_counts, *,
                      noise_fraction: float = 1.0) -> np.ndarray:
    """Round uint16 HDR codes to the noise-bounded steps of :func:`noise_steps`.

    Parameters
    ----------
    codes : (H, W, 3) uint16, ``radiance = codes * scale_factor`` (``FILL_VALUE`` missing)
    scale_factor : radiance per code [counts]
    noise_counts : (H, W, 3) pixel noise [counts] (:func:`pixel_noise_counts`)
    noise_fraction : bound of the step as a fraction of the noise

    Returns
    -------
    uint16 codes: each a multiple of its step (nearest, ties up; a code whose rounding would
    pass ``MAX_CODE`` is kept); ``FILL_VALUE`` kept.
    ``|result - codes| * scale_factor <= noise_fraction * noise / 2``.
    """
    c = np.asarray(codes)
    if c.dtype != np.uint16:
        raise BadInputError("codes", f"dtype {c.dtype}: expected uint16")
    if not (np.isfinite(scale_factor) and scale_factor > 0):
        raise BadInputError("scale_factor", f"{scale_factor}: must be positive")
    noise = np.asarray(noise_counts, np.float64)
    if noise.shape != c.shape:
        raise BadInputError("noise_counts", f"shape {noise.shape} != codes {c.shape}")
    return quantise_to_steps(c, noise_steps(noise / scale_factor,
                                            noise_fraction=noise_fraction))


def noise_bounded_steps(codes, scale_factor: float, code_noise, *, noise_fraction: float,
                        bayer_pattern: str | None, reduction: float = 1.0) -> np.ndarray:
    """The step of every pixel from the per-code noise table of :func:`code_noise_counts`, the
    demosaic class and the reduction (module docstring): a table lookup per pixel.

    Returns
    -------
    uint16 array like ``codes`` (powers of two).
    """
    c = np.asarray(codes)
    red = float(max(reduction, 1.0))
    if bayer_pattern is None:
        return noise_steps(code_noise / red / scale_factor, noise_fraction=noise_fraction)[c]
    if red > 1.0:  # a reduced image mixes measured and interpolated sites
        return noise_steps(code_noise * DEMOSAIC_FACTORS[2] / red / scale_factor,
                           noise_fraction=noise_fraction)[c]
    table = np.stack([noise_steps(code_noise * f / scale_factor, noise_fraction=noise_fraction)
                      for f in DEMOSAIC_FACTORS])
    return table[demosaic_noise_class(c.shape[:2], bayer_pattern), c]
