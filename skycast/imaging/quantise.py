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

__all__ = ["demosaic_noise_factor", "pixel_noise_counts", "quantise_to_noise", "noise_steps"]

_SITES = {"RGGB": "RGGB", "BGGR": "BGGR", "GRBG": "GRBG", "GBRG": "GBRG"}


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
    if bayer_pattern not in _SITES:
        raise BadInputError("bayer_pattern", f"{bayer_pattern!r}: use one of {sorted(_SITES)}")
    h, w = shape
    yy = (np.arange(h) % 2)[:, None]
    xx = (np.arange(w) % 2)[None, :]
    tile = np.array(list(bayer_pattern)).reshape(2, 2)
    colour = tile[yy, xx]  # (H, W) colour measured at each site
    out = np.empty((h, w, 3), np.float32)
    half, root = np.float32(0.5), np.float32(2 ** -0.5)
    # G: measured at G sites, else the mean of four G neighbours
    out[..., 1] = np.where(colour == "G", 1.0, half)
    for band, c in ((0, "R"), (2, "B")):
        other = "B" if c == "R" else "R"
        out[..., band] = np.where(colour == c, 1.0, np.where(colour == other, half, root))
    return out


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


def noise_steps(noise_codes, *, noise_fraction: float = 1.0) -> np.ndarray:
    """Largest power-of-two step [codes] at most ``noise_fraction * noise`` (1 where the noise
    is below one code or unknown).

    Parameters
    ----------
    noise_codes : array, pixel noise in code units (noise [counts] / scale_factor)
    noise_fraction : the step's bound as a fraction of the noise (0 < f <= 2)

    Returns
    -------
    int64 array like ``noise_codes``: 1, 2, 4, ... up to 2**15
    """
    if not 0 < noise_fraction <= 2:
        raise BadInputError("noise_fraction", f"{noise_fraction}: must be in (0, 2]")
    s = np.nan_to_num(np.asarray(noise_codes, np.float64) * noise_fraction, nan=1.0)
    n = np.floor(np.log2(np.clip(s, 1.0, 2.0 ** 15)))
    return (2 ** n.astype(np.int64)).astype(np.int64)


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
    pass ``MAX_CODE`` is kept); ``FILL_VALUE`` kept. ``|result - codes| * scale_factor <= noise_fraction * noise / 2``.
    """
    c = np.asarray(codes)
    if c.dtype != np.uint16:
        raise BadInputError("codes", f"dtype {c.dtype}: expected uint16")
    if not (np.isfinite(scale_factor) and scale_factor > 0):
        raise BadInputError("scale_factor", f"{scale_factor}: must be positive")
    noise = np.asarray(noise_counts, np.float64)
    if noise.shape != c.shape:
        raise BadInputError("noise_counts", f"shape {noise.shape} != codes {c.shape}")
    s = noise_steps(noise / scale_factor, noise_fraction=noise_fraction)
    ci = c.astype(np.int64)
    q = (ci + s // 2) // s * s
    q = np.where(q > MAX_CODE, ci, q)  # the top of the code range stays as it is
    return np.where(c == FILL_VALUE, FILL_VALUE, q).astype(np.uint16)
