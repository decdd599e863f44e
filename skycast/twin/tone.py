"""The tone and colour response of an 8-bit sky camera (JPEG "look"), for the twin.

A consumer or TSI-like camera does not store radiance: its JPEG codes are linear sensor RGB
after white balance, a colour-correction matrix that raises saturation (camera RGB to sRGB
primaries, the off-diagonal terms are negative), the sRGB transfer curve and a contrast
S-curve. This is why clear sky in real JPEG sky images is much bluer (SWIMSEG clear-sky
R / B median 0.47) than a plain 1/2.2 gamma of linear radiance with R / B = 0.55 gives (0.76).

:func:`camera_tone` applies that chain to linear radiance; :data:`TSI_TONE` is the twin's
TSI-like camera, chosen so that the twin's clear and cloudy R / B and brightness distributions
match the real labelled SWIMSEG patches of 2013-2014 (the 2015 capture days are held out; see
``docs/DETECT.md``). :func:`random_tone` draws camera responses over the range of real
cameras, used to train the learned cloud classifier so that it does not depend on one
camera's response (domain randomisation).

References
----------
IEC 61966-2-1:1999, Multimedia systems - colour measurement and management - Part 2-1: default
RGB colour space - sRGB (the transfer curve).
Tobin, J. et al. (2017). Domain randomization for transferring deep neural networks from
simulation to the real world. IROS 2017, 23-30. doi:10.1109/IROS.2017.8202133
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CameraTone", "TSI_TONE", "camera_tone", "random_tone", "srgb_oetf"]


@dataclass(frozen=True)
class CameraTone:
    """Parameters of an 8-bit camera response.

    Attributes
    ----------
    saturation : float
        Colour-matrix saturation boost s: ``M = (1 + s) I - s J / 3`` (J all ones) [1].
    wb_red, wb_blue : float
        White-balance gains of red and blue relative to green [1].
    key : float
        Auto exposure: the median sky radiance maps to this linear level [1, 0..1]
        (0.18 is a mid grey).
    contrast : float
        Strength of the S-curve after the sRGB curve [1, 0 = none].
    """

    saturation: float = 1.0
    wb_red: float = 1.0
    wb_blue: float = 1.0
    key: float = 0.18
    contrast: float = 0.1


TSI_TONE = CameraTone(saturation=1.5, wb_red=1.0, wb_blue=1.0, key=0.4, contrast=0.1)
"""The twin TSI-like camera (module docstring)."""


def srgb_oetf(x: np.ndarray) -> np.ndarray:
    """sRGB transfer curve of linear values in [0, 1] (IEC 61966-2-1)."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def camera_tone(rgb_linear: np.ndarray, tone: CameraTone = TSI_TONE, *,
                valid: np.ndarray | None = None, scale: float | None = None) -> np.ndarray:
    """Display values in [0, 1], (h, w, 3) float32, from linear radiance (h, w, 3).

    Parameters
    ----------
    rgb_linear : ndarray (h, w, 3)
        Linear radiance, any positive unit (NaN treated as 0).
    tone : CameraTone
    valid : ndarray (h, w) bool, optional
        Pixels whose median sets the auto exposure (default: all positive pixels).
    scale : float, optional
        Fixed exposure (linear level per radiance unit) instead of the auto exposure.
    """
    x = np.nan_to_num(np.asarray(rgb_linear, dtype=np.float32), nan=0.0)
    if scale is None:
        lum = x.mean(axis=2)
        m = (lum > 0) if valid is None else (np.asarray(valid, bool) & (lum > 0))
        med = float(np.median(lum[m])) if m.any() else 1.0
        scale = tone.key / max(med, 1e-12)
    x = x * np.float32(scale)
    x = x * np.array([tone.wb_red, 1.0, tone.wb_blue], dtype=np.float32)
    s = np.float32(tone.saturation)
    mean = x.mean(axis=2, keepdims=True)
    x = np.maximum(mean + (1.0 + s) * (x - mean), 0.0)
    y = srgb_oetf(x).astype(np.float32)
    if tone.contrast:
        c = np.float32(tone.contrast)
        y = y + c * y * (1.0 - y) * (2.0 * y - 1.0) * 2.0  # S-curve about mid grey
    return np.clip(y, 0.0, 1.0).astype(np.float32)


def random_tone(rng: np.random.Generator) -> CameraTone:
    """A camera response drawn over the range of real 8-bit sky cameras (module docstring):
    saturation 0.3-2.0, white balance +-15 %, exposure key 0.1-0.5, contrast 0-0.35."""
    return CameraTone(saturation=float(rng.uniform(0.3, 2.0)),
                      wb_red=float(rng.uniform(0.85, 1.15)),
                      wb_blue=float(rng.uniform(0.85, 1.15)),
                      key=float(np.exp(rng.uniform(np.log(0.1), np.log(0.5)))),
                      contrast=float(rng.uniform(0.0, 0.35)))
