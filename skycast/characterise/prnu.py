"""Photoresponse non-uniformity and the flat reference (seed section 2.5.3).

The seed: "The most direct approach to PRNU correction uses flat-field measurements (uniform
lighting over the entire field of view) ... An alternative method is to use an illumination
source that produces a smooth image ... The resulting image can then be fit with a surface, and
deviations of a given pixel from this surface can be considered the non-uniformity of that
pixel ... a 5th order surface ... separate fits are used for each color channel. Before fitting
... a row-by-row adjustment was applied to remove the imbalance in output from the A/D
converters."

- :func:`smooth_surface`: the 5th-order polynomial surface of pixel position, one per colour
  channel (fitted on a regular subsample with two robust passes, evaluated separably so that a
  2048 x 2048 image needs no more memory than a few images);
- :func:`prnu_map`: the per-pixel gains ``b_ij = s_ij / <s_ij>`` after balancing the A/D halves
  (optional), and :func:`prnu_percent` their spread, with the temporal noise left in the mean
  frame removed;
- :func:`flat_reference`: the relative-gain map the ingest divides by (mean 1 per channel):
  ``uniform`` (the direct approach: a uniformly lit flat keeps the lens vignetting and the A/D
  halves in the reference) or ``surface`` (a smooth source: small-scale non-uniformity only,
  which "fails to correct large-scale nonuniformity", as the seed notes).
"""

from __future__ import annotations

import numpy as np

from skycast.characterise.stack import channel_index, channel_names
from skycast.errors import BadInputError
from skycast.imaging.radiometry import balance_halves

__all__ = ["smooth_surface", "prnu_map", "prnu_percent", "flat_reference", "flat_uniform",
           "flat_surface"]


def _subgrids(shape: tuple[int, int], pattern: str | None):
    """(channel, row slice, col slice) of the regular sub-lattices of each colour channel."""
    if pattern is None:
        return [(0, slice(0, None), slice(0, None))]
    idx = channel_index((2, 2), pattern)
    return [(int(idx[r, c]), slice(r, None, 2), slice(c, None, 2)) for r in (0, 1) for c in (0, 1)]


def _powers(v: np.ndarray, order: int) -> np.ndarray:
    return np.stack([v**k for k in range(order + 1)])


def smooth_surface(image, *, pattern: str | None = None, order: int = 5, step: int | None = None,
                   mask=None, reject_sigma: float = 5.0) -> np.ndarray:
    """Polynomial surface of total degree ``order`` in pixel position, per colour channel.

    Parameters
    ----------
    image : (H, W) mean dark-corrected signal [counts]
    pattern : Bayer pattern (one surface per channel over its pixels) or None
    order : total degree (seed: 5)
    step : fit on every ``step``-th site of each channel's lattice (default: about 96 x 96
        sites per lattice, plenty for the 21 terms of a 5th-order surface)
    mask : optional (H, W) bool, pixels allowed in the fit (e.g. not hot)
    reject_sigma : the second pass leaves out sites beyond this many robust sigmas

    Returns
    -------
    (H, W) float32 surface [counts]

    References
    ----------
    Urquhart (2014), section 2.5.3, eq. 2.4.
    """
    img = np.asarray(image, np.float64)
    if img.ndim != 2:
        raise BadInputError("surface fit", f"need an (H, W) image, got shape {img.shape}")
    h, w = img.shape
    out = np.empty((h, w), np.float32)
    rows = (np.arange(h) - (h - 1) / 2) / (h / 2)
    cols = (np.arange(w) - (w - 1) / 2) / (w / 2)
    terms = [(i, j) for i in range(order + 1) for j in range(order + 1 - i)]
    by_ch: dict[int, list] = {}
    for c, rs, cs in _subgrids((h, w), pattern):
        by_ch.setdefault(c, []).append((rs, cs))
    for _c, grids in by_ch.items():
        a_parts, y_parts = [], []
        for rs, cs in grids:
            sub = img[rs, cs]
            st = step or max(1, max(sub.shape) // 96)
            rr = rows[rs][::st]
            cc = cols[cs][::st]
            ys = sub[::st, ::st]
            ok = np.isfinite(ys)
            if mask is not None:
                ok &= np.asarray(mask, bool)[rs, cs][::st, ::st]
            gr, gc = np.meshgrid(rr, cc, indexing="ij")
            a_parts.append(np.stack([gr[ok] ** i * gc[ok] ** j for i, j in terms], axis=1))
            y_parts.append(ys[ok])
        a = np.concatenate(a_parts)
        y = np.concatenate(y_parts)
        if y.size < len(terms):
            raise BadInputError("surface fit", f"{y.size} usable sites cannot fit an order "
                                f"{order} surface")
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        res = y - a @ coef
        s = 1.4826 * np.median(np.abs(res - np.median(res)))
        keep = np.abs(res) <= reject_sigma * max(s, 1e-12)
        if keep.sum() >= len(terms) and not keep.all():
            coef, *_ = np.linalg.lstsq(a[keep], y[keep], rcond=None)
        cm = np.zeros((order + 1, order + 1))
        for (i, j), v in zip(terms, coef, strict=True):
            cm[i, j] = v
        for rs, cs in grids:
            pr = _powers(rows[rs], order)  # (order+1, h')
            pc = _powers(cols[cs], order)  # (order+1, w')
            out[rs, cs] = (pr.T @ cm @ pc).astype(np.float32)
    return out


def prnu_map(mean_signal, *, pattern: str | None = None, order: int = 5, ad_halves: bool = False,
             mask=None) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel gains b_ij: the mean signal over its smooth surface (seed section 2.5.3).

    Parameters
    ----------
    mean_signal : (H, W) frame-averaged dark-corrected signal of a flat or smooth source
    pattern : Bayer pattern or None
    order : surface degree (seed: 5)
    ad_halves : balance the two A/D halves first (:func:`skycast.imaging.radiometry.
        balance_halves`, the seed's row-by-row adjustment)
    mask : pixels allowed in the surface fit (e.g. not hot)

    Returns
    -------
    b : (H, W) float32 gains [1] (mean about 1)
    surface : (H, W) float32 the surface of the (balanced) signal [counts]
    """
    s = np.asarray(mean_signal, np.float32)
    if ad_halves:
        s = balance_halves(s, pattern=pattern)
    surf = smooth_surface(s, pattern=pattern, order=order, mask=mask)
    if np.any(surf <= 0):
        raise BadInputError("flat frames", "the fitted surface is not positive everywhere: "
                            "is the flat lit above the dark level?")
    return (s / surf).astype(np.float32), surf


def prnu_percent(b, *, pattern: str | None = None, noise_rel_var=None, mask=None,
                 clip_sigma: float = 8.0) -> dict:
    """PRNU in percent per channel and pooled: the spread of the gains b_ij.

    ``PRNU^2 = var(b) - mean(noise_rel_var)``: the variance the temporal noise of the averaged
    frames leaves in ``b`` is removed. Pixels beyond ``clip_sigma`` robust sigmas (defects, hot
    pixels) and outside ``mask`` are left out.

    Returns
    -------
    dict ``{channel: percent, ..., 'pooled': percent}`` plus ``'<channel>_noise'`` entries with
    the removed noise [percent].
    """
    b = np.asarray(b, np.float64)
    idx = channel_index(b.shape, pattern)
    names = channel_names(pattern)
    ok = np.isfinite(b)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    nv = None if noise_rel_var is None else np.asarray(noise_rel_var, np.float64)
    out = {}
    pooled_num = pooled_den = pooled_noise = 0.0
    for c, name in enumerate(names):
        sel = ok & (idx == c)
        v = b[sel]
        if v.size < 10:
            continue
        med = np.median(v)
        s = 1.4826 * np.median(np.abs(v - med))
        keep = np.abs(v - med) <= clip_sigma * max(s, 1e-12)
        v = v[keep] / np.mean(v[keep])
        var = float(np.var(v))
        noise = float(np.mean(nv[sel][keep])) if nv is not None else 0.0
        out[name] = 100.0 * np.sqrt(max(var - noise, 0.0))
        out[f"{name}_noise"] = 100.0 * np.sqrt(max(noise, 0.0))
        pooled_num += var * v.size
        pooled_noise += noise * v.size
        pooled_den += v.size
    if pooled_den == 0:
        raise BadInputError("flat frames", "no usable pixels for the PRNU")
    out["pooled"] = 100.0 * np.sqrt(max((pooled_num - pooled_noise) / pooled_den, 0.0))
    return out


def _normalise(f: np.ndarray, pattern: str | None) -> np.ndarray:
    idx = channel_index(f.shape, pattern)
    out = np.empty_like(f, dtype=np.float32)
    for c in np.unique(idx):
        sel = idx == c
        out[sel] = f[sel] / np.mean(f[sel])
    return out


def flat_uniform(mean_signal, *, pattern: str | None = None, ad_halves: bool = False,
                 order: int = 5, mask=None) -> np.ndarray:
    """Direct approach: a uniformly lit flat divided by its channel mean (vignetting kept)."""
    s = np.asarray(mean_signal, np.float64)
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise BadInputError("flat frames", "the flat signal is not above the dark level "
                            "everywhere")
    return _normalise(s, pattern)


def flat_surface(mean_signal, *, pattern: str | None = None, ad_halves: bool = False,
                 order: int = 5, mask=None) -> np.ndarray:
    """Smooth source: the signal over its 5th-order surface (small-scale gains only)."""
    s = np.asarray(mean_signal, np.float32)
    bal = balance_halves(s, pattern=pattern) if ad_halves else s
    surf = smooth_surface(bal, pattern=pattern, order=order, mask=mask)
    if np.any(surf <= 0):
        raise BadInputError("flat frames", "the fitted surface is not positive everywhere")
    return _normalise(s / surf, pattern)


def flat_reference(mean_signal, *, method: str = "uniform", pattern: str | None = None,
                   ad_halves: bool = False, order: int = 5, mask=None) -> np.ndarray:
    """The flat (relative gain) reference, mean 1 per channel, by a method of
    :data:`skycast.characterise.interface.METHODS` (``uniform`` or ``surface``)."""
    from skycast.characterise.interface import get_method

    return get_method(method)(mean_signal, pattern=pattern, ad_halves=ad_halves,
                                    order=order, mask=mask)
