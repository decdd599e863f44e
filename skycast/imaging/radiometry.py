"""Dark-field and photoresponse-nonuniformity (PRNU) correction of raw frames (seed 2.5.1-2.5.3).

The radiometric uniformity correction of the seed (Urquhart 2014, eq. 2.2) is

.. math:: s_{ij}(I, t) = \\sum_{m=0}^{M} b_{ij,m} \\left(c_{ij}(I, t) - a_{ij}(t)\\right)^m

with the dark frame :math:`a_{ij}(t)` (eq. 2.3, the mean of several dark frames at integration time
``t``) and flat-field coefficients :math:`b_{ij,m}` fitted per pixel by eq. 2.4 against a smooth
surface (a 5th-order polynomial of pixel position, one per colour channel of the CFA). The common
special case M = 1, :math:`b_{ij,0} = 0`, :math:`b_{ij,1} = 1 / f_{ij}` divides by a relative gain
("flat") map :math:`f_{ij}` whose mean is 1.

All functions take and return counts [DN] as float32 arrays; none do any I/O.
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_pattern

__all__ = [
    "master_dark",
    "dark_subtract",
    "flat_correct",
    "relative_gain",
    "fit_surface",
    "fit_uniformity_coefficients",
    "apply_uniformity",
    "cfa_channel_index",
]


def cfa_channel_index(shape: tuple[int, int], pattern: str) -> np.ndarray:
    """Colour index (0 R, 1 G, 2 B) of every pixel of a Bayer colour filter array.

    Parameters
    ----------
    shape : (H, W)
    pattern : {'RGGB', 'BGGR', 'GRBG', 'GBRG'}
        Colours of the 2x2 tile read row by row from the top-left pixel.

    Returns
    -------
    (H, W) uint8
    """
    p = check_pattern(pattern)
    code = {"R": 0, "G": 1, "B": 2}
    tile = np.array([[code[p[0]], code[p[1]]], [code[p[2]], code[p[3]]]], dtype=np.uint8)
    h, w = shape
    return np.tile(tile, ((h + 1) // 2, (w + 1) // 2))[:h, :w]


def master_dark(dark_frames) -> np.ndarray:
    """Dark-response reference :math:`a_{ij}(t)`: the mean of dark frames at one integration time.

    Seed section 2.5.2: "The dark image term a_ij(t) is obtained by averaging several frames at
    integration time t" (ten frames on the USI; bias about 40 counts of 4095).

    Parameters
    ----------
    dark_frames : (n, H, W) array of counts, taken with the lens capped

    Returns
    -------
    (H, W) float32 [counts]
    """
    d = np.asarray(dark_frames)
    if d.ndim != 3 or d.shape[0] < 1:
        raise BadInputError("dark frames", f"need a (n, H, W) stack, got shape {d.shape}")
    return d.astype(np.float64).mean(axis=0).astype(np.float32)


def dark_subtract(counts, dark) -> np.ndarray:
    """Dark-field corrected signal, seed eq. 2.3: :math:`s^d_{ij} = c_{ij} - a_{ij}(t)`.

    Parameters
    ----------
    counts : (..., H, W) array [counts]
    dark : scalar or (H, W) array [counts]
        The dark frame for the same integration time (a scalar bias is accepted).

    Returns
    -------
    float32 array like ``counts`` [counts]; may be slightly negative where the signal is below
    the dark level (read noise), which is kept so that averages stay unbiased.
    """
    c = np.asarray(counts, dtype=np.float32)
    a = np.asarray(dark, dtype=np.float32)
    if a.ndim and a.shape != c.shape[-2:]:
        raise BadInputError("dark", f"dark frame shape {a.shape} does not match frames {c.shape[-2:]}")
    return c - a


def flat_correct(signal, flat) -> np.ndarray:
    """First-order PRNU correction (seed eq. 2.2 with M = 1, b_ij,1 = 1 / flat_ij).

    Parameters
    ----------
    signal : (..., H, W) dark-corrected signal [counts]
    flat : (H, W) relative gain [1], the pixel's response under uniform light divided by the
        mean response of its colour channel (mean 1).

    Returns
    -------
    float32 array like ``signal`` [counts]
    """
    f = np.asarray(flat, dtype=np.float32)
    s = np.asarray(signal, dtype=np.float32)
    if f.ndim and f.shape != s.shape[-2:]:
        raise BadInputError("flat", f"flat map shape {f.shape} does not match frames {s.shape[-2:]}")
    if np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise BadInputError("flat", "flat-field gains must be positive and finite")
    return s / f


def relative_gain(flat_frames, dark, *, pattern: str | None = None) -> np.ndarray:
    """Relative gain map from uniformly lit flat-field frames (seed 2.5.3, "the most direct approach").

    Parameters
    ----------
    flat_frames : (n, H, W) raw counts under uniform illumination, one integration time
    dark : scalar or (H, W) dark frame for that integration time [counts]
    pattern : Bayer pattern, or None for a monochrome sensor. Each colour channel of a CFA is
        normalised to mean 1 separately (the channels respond differently to the same light).

    Returns
    -------
    (H, W) float32 relative gain [1]
    """
    mean = dark_subtract(np.asarray(flat_frames, dtype=np.float64).mean(axis=0), dark)
    mean = mean.astype(np.float64)
    gain = np.empty_like(mean)
    if pattern is None:
        gain[:] = mean / mean.mean()
    else:
        idx = cfa_channel_index(mean.shape, pattern)
        for c in range(3):
            sel = idx == c
            gain[sel] = mean[sel] / mean[sel].mean()
    if np.any(gain <= 0):
        raise BadInputError("flat frames", "flat-field signal is not above the dark level everywhere")
    return gain.astype(np.float32)


def _poly_terms(rows: np.ndarray, cols: np.ndarray, order: int) -> np.ndarray:
    terms = [rows**i * cols**j for i in range(order + 1) for j in range(order + 1 - i)]
    return np.stack(terms, axis=-1)


def fit_surface(image, *, order: int = 5, pattern: str | None = None, step: int = 4) -> np.ndarray:
    """Smooth polynomial surface :math:`\\langle s^d_{ij} \\rangle` fitted to an image (seed 2.5.3).

    The seed fits a 5th-order surface in pixel position to the ten-frame mean of a smooth
    source, separately for each CFA colour channel; deviations of a pixel from it are its
    non-uniformity.

    Parameters
    ----------
    image : (H, W) mean dark-corrected signal [counts]
    order : total polynomial degree (seed: 5)
    pattern : Bayer pattern for one fit per colour channel; None for a single fit
    step : fit on every ``step``-th pixel of each channel (the surface is smooth); 1 uses all

    Returns
    -------
    (H, W) float32 surface [counts]
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise BadInputError("surface fit", f"need an (H, W) image, got shape {img.shape}")
    h, w = img.shape
    r = (np.arange(h) - (h - 1) / 2) / (h / 2)
    c = (np.arange(w) - (w - 1) / 2) / (w / 2)
    rr, cc = np.meshgrid(r, c, indexing="ij")
    idx = np.zeros((h, w), np.uint8) if pattern is None else cfa_channel_index((h, w), pattern)
    out = np.empty_like(img)
    sub = np.zeros((h, w), bool)
    sub[:: max(1, step), :: max(1, step)] = True
    if pattern is not None:  # make sure every channel is sampled
        for dr in (0, 1):
            for dc in (0, 1):
                sub[dr :: 2 * max(1, step), dc :: 2 * max(1, step)] = True
    for ch in np.unique(idx):
        sel = idx == ch
        fit_sel = sel & sub & np.isfinite(img)
        a = _poly_terms(rr[fit_sel], cc[fit_sel], order)
        coef, *_ = np.linalg.lstsq(a, img[fit_sel], rcond=None)
        out[sel] = _poly_terms(rr[sel], cc[sel], order) @ coef
    return out.astype(np.float32)


def fit_uniformity_coefficients(mean_signals, surfaces, *, order: int = 2) -> np.ndarray:
    """Per-pixel flat-field coefficients :math:`b_{ij,m}` of seed eq. 2.4.

    For every pixel, fits :math:`\\langle s^d_{ij}(t)\\rangle = \\sum_m b_{ij,m}
    (\\overline{s^d_{ij}(t)})^m` over the K integration times by least squares.

    Parameters
    ----------
    mean_signals : (K, H, W) frame-averaged dark-corrected signal at K integration times [counts]
    surfaces : (K, H, W) the smooth surfaces fitted to them (:func:`fit_surface`) [counts]
    order : M of eq. 2.4 (the seed uses M = 2); needs K >= M + 1

    Returns
    -------
    (M + 1, H, W) float32 coefficients, ``b[m]`` multiplying the m-th power.
    """
    x = np.asarray(mean_signals, dtype=np.float64)
    y = np.asarray(surfaces, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 3:
        raise BadInputError("uniformity fit", f"shapes differ or are not (K, H, W): {x.shape}, {y.shape}")
    k = x.shape[0]
    if k < order + 1:
        raise BadInputError("uniformity fit", f"{k} integration times cannot fit order {order}")
    # scale for conditioning
    scale = max(float(np.nanmax(np.abs(x))), 1.0)
    xs = x / scale
    pw = np.stack([xs**m for m in range(order + 1)], axis=-1)  # (K, H, W, M+1)
    ata = np.einsum("khwm,khwn->hwmn", pw, pw)
    aty = np.einsum("khwm,khw->hwm", pw, y)
    ata += np.eye(order + 1) * 1e-12
    b = np.linalg.solve(ata, aty[..., None])[..., 0]  # (H, W, M+1)
    b = b / scale ** np.arange(order + 1)
    return np.moveaxis(b, -1, 0).astype(np.float32)


def apply_uniformity(signal, coeffs) -> np.ndarray:
    """Apply seed eq. 2.2: :math:`s = \\sum_m b_{ij,m} (s^d)^m` (Horner's scheme).

    Parameters
    ----------
    signal : (..., H, W) dark-corrected signal [counts]
    coeffs : (M + 1, H, W) coefficients from :func:`fit_uniformity_coefficients`

    Returns
    -------
    float32 array like ``signal`` [counts]
    """
    s = np.asarray(signal, dtype=np.float64)
    b = np.asarray(coeffs, dtype=np.float64)
    if b.ndim != 3 or b.shape[1:] != s.shape[-2:]:
        raise BadInputError("uniformity", f"coefficients {b.shape} do not match frames {s.shape}")
    out = np.zeros_like(s) + b[-1]
    for m in range(b.shape[0] - 2, -1, -1):
        out = out * s + b[m]
    return out.astype(np.float32)
