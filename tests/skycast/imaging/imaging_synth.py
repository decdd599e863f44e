"""Synthetic ground truth for the imaging tests: a known radiance field rendered into raw brackets.

Noise numbers are the seed's (Urquhart 2014, sec. 2.5.2 and 2.5.6): gain 0.174 counts per
electron, dark bias about 40 counts with a column fixed pattern (32..47 counts), read noise
about 3.6 counts, 12-bit full scale 4095, exposures separated by factors of four.
"""

from __future__ import annotations

import numpy as np

GAIN = 0.174  # counts per electron
READ_NOISE = 3.6  # counts
BIAS = 40.0  # counts
FULL_SCALE = 4095
TIMES_S = (0.0015, 0.006, 0.024)  # t, 4t, 16t (the seed's Fig. 2.8 uses 1.5, 6, 24 ms)


def fixed_pattern(shape, rng) -> np.ndarray:
    """Dark bias map: 40 counts, column pattern and two A/D halves (seed Fig. 2.6a), 32..47."""
    h, w = shape
    cols = 40 + 3.0 * np.cos(np.linspace(-np.pi, np.pi, w)) + rng.normal(0, 0.7, w)
    cols[: w // 2] -= 1.0
    bias = np.broadcast_to(cols, (h, w)) + rng.normal(0, 0.5, (h, w))
    return np.clip(bias, 32, 47).astype(np.float64)


def prnu(shape, rng, sd=0.01) -> np.ndarray:
    return 1.0 + rng.normal(0, sd, shape)


def render_frame(signal_counts, bias, gain_map, rng, *, read_noise=READ_NOISE):
    """One 12-bit raw frame: Poisson electrons, PRNU, bias, read noise, clip, round."""
    e = rng.poisson(np.clip(signal_counts * gain_map, 0, None) / GAIN)
    c = e * GAIN + bias + rng.normal(0, read_noise, np.shape(signal_counts))
    return np.clip(np.rint(c), 0, FULL_SCALE).astype(np.uint16)


def render_bracket(radiance_counts, rng, *, times_s=TIMES_S, bias=None, gain_map=None):
    """Render a (H, W) field of counts-at-the-longest-exposure into n raw frames.

    Returns frames (n, H, W) uint16.
    """
    t = np.asarray(times_s)
    bias = BIAS if bias is None else bias
    gain_map = 1.0 if gain_map is None else gain_map
    return np.stack(
        [render_frame(radiance_counts * tk / t[-1], bias, gain_map, rng) for tk in t]
    )


def dark_frames(bias, rng, n=10):
    shape = np.shape(bias)
    return np.stack([render_frame(np.zeros(shape), bias, 1.0, rng) for _ in range(n)])


def log_uniform(shape, lo, hi, rng):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), shape))


def smooth_sky(h, w, rng, *, lo=150.0, hi=40000.0):
    """A smooth RGB radiance field [counts at the longest exposure], blue sky with brighter
    'clouds', spanning lo..hi counts; smooth on the pixel scale so bilinear demosaicing is exact
    to a small fraction."""
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    base = np.exp(np.log(lo) + (np.log(hi) - np.log(lo)) * (0.5 + 0.5 * np.sin(3 * xx + 2 * yy)))
    clouds = 1 + 0.5 * np.cos(5 * xx - 4 * yy + rng.uniform(0, 6))
    lum = base * clouds / 1.5
    rgb = np.stack([0.6 * lum, 0.8 * lum, 1.0 * lum], axis=-1)
    return np.clip(rgb, lo * 0.5, hi)


def gamma_bracket(radiance, times_s, rng, *, gamma=2.2, noise=0.5):
    """8-bit exposures of a known response Z = 255 * clip(E t)^(1/gamma) (plus noise, rounded)."""
    out = []
    for tk in times_s:
        x = np.clip(radiance * tk, 0, 1)
        z = 255 * x ** (1 / gamma) + (rng.normal(0, noise, x.shape) if noise else 0)
        out.append(np.clip(np.rint(z), 0, 255).astype(np.uint8))
    return out


def true_g(gamma=2.2):
    """True log inverse response of :func:`gamma_bracket`, normalised to g(128) = 0."""
    z = np.arange(256, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return gamma * np.log(z / 128.0)
