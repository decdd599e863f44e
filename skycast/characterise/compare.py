"""Radiometric error of an ingested image against the true radiance (twin checks).

A camera's absolute scale is not known from a characterisation, so the measured RGB is scaled
by one factor (the median ratio of luminance to the truth over the compared pixels); what is
left is the spatial (dark level, PRNU, vignetting, A/D halves), nonlinear and colour error that
dark and flat references, the linear window and the colour-correction matrix remove.
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_rgb

__all__ = ["radiometric_error", "smooth_mask"]


def smooth_mask(truth, *, size: int = 5, tolerance: float = 0.05) -> np.ndarray:
    """(H, W) bool pixels whose true luminance is within ``tolerance`` of its ``size`` x
    ``size`` neighbourhood's median (away from cloud edges, where demosaicing mixes)."""
    import cv2

    lum = np.nan_to_num(np.asarray(truth, np.float64).mean(-1)).astype(np.float32)
    lo = cv2.erode(lum, np.ones((size, size), np.uint8))
    hi = cv2.dilate(lum, np.ones((size, size), np.uint8))
    with np.errstate(invalid="ignore", divide="ignore"):
        return (hi - lo) <= tolerance * lum


def radiometric_error(measured, truth, *, mask=None, bright_quantile: float = 0.995) -> dict:
    """Relative error of measured linear RGB against true radiance after one global scale.

    Parameters
    ----------
    measured : (H, W, 3) linear RGB (any unit)
    truth : (H, W, 3) true radiance [W m-2 sr-1]
    mask : (H, W) bool pixels to compare (default: finite, positive truth)
    bright_quantile : pixels brighter than this quantile of the truth are left out (the
        saturated sun, whose composite is only a lower bound)

    Returns
    -------
    dict: ``scale`` (measured per unit radiance), ``median_abs_rel_error`` and
    ``p90_abs_rel_error`` over channels and pixels, ``channel_median_abs_rel_error`` (R, G, B),
    ``rbr_median_abs_rel_error`` (red-blue ratio, seed 2.5.7), ``pixels``.
    """
    m = check_rgb(measured, source="radiometric error").astype(np.float64)
    t = check_rgb(truth, source="radiometric error", name="truth").astype(np.float64)
    if m.shape != t.shape:
        raise BadInputError("radiometric error", f"measured {m.shape} and truth {t.shape} "
                            "differ in shape")
    lum_t = t.mean(-1)
    ok = np.isfinite(lum_t) & (lum_t > 0) & np.all(np.isfinite(m), axis=-1)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    if not ok.any():
        raise BadInputError("radiometric error", "no pixels to compare")
    ok &= lum_t <= np.quantile(lum_t[ok], bright_quantile)
    scale = float(np.median(m.mean(-1)[ok] / lum_t[ok]))
    rel = m[ok] / (scale * t[ok]) - 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        rbr = (m[ok, 0] / m[ok, 2]) / (t[ok, 0] / t[ok, 2]) - 1.0
    a = np.abs(rel)
    return {"scale": scale, "median_abs_rel_error": float(np.median(a)),
            "p90_abs_rel_error": float(np.percentile(a, 90)),
            "channel_median_abs_rel_error": [float(np.median(a[:, c])) for c in range(3)],
            "rbr_median_abs_rel_error": float(np.nanmedian(np.abs(rbr))),
            "pixels": int(ok.sum())}
