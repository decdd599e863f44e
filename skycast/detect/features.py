"""Per-pixel cloud-detection features (seed section 4.2.1).

Colour features work on either encoding of an image:

- ``"linear"``: HDR radiance (or any quantity proportional to it), float, NaN for missing;
- ``"display"``: 8-bit codes 0-255 as delivered by a JPEG/PNG camera (tone curve applied).

Ratios are scale-free, so they need no exposure or radiometric calibration; the intensity
feature is divided by the median of the image's sky so that it is too. Geometric features
(pixel zenith angle, scattering or sun-pixel angle) need a camera model and the sun's position
(``CameraModel.view_directions``, :func:`skycast.geometry.rays.scattering_angle_deg`).

Features (all float32, shape (h, w)):

- ``rbr``: red-blue ratio R / B (section 4.2.1);
- ``nrbr``: normalised blue-red ratio (B - R) / (B + R) of Li et al. (2011), high for clear sky;
- ``saturation``: ``S = 1 - 3 min(R, G, B) / (R + G + B)`` (eq. 4.1);
- ``intensity``: (R + G + B) / 3;
- ``texture``: local standard deviation over a ``size`` x ``size`` window, relative to the local
  mean (a coefficient of variation: clouds have structure, clear sky is smooth).

References
----------
Urquhart, B. (2014), section 4.2.1 and eq. 4.1.
Li, Q., Lu, W. and Yang, J. (2011). A hybrid thresholding algorithm for cloud detection on
ground-based color images. J. Atmos. Oceanic Technol. 28, 1286-1296.
doi:10.1175/JTECH-D-11-00009.1
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from skycast.geometry.rays import scattering_angle_deg

__all__ = [
    "Encoding",
    "as_float_rgb",
    "rbr",
    "nrbr",
    "saturation",
    "local_mean",
    "local_texture",
    "colour_features",
    "FEATURE_NAMES",
    "HDR_FEATURE_NAMES",
    "hdr_features",
]

Encoding = Literal["linear", "display"]

_EPS = {"linear": 1e-6, "display": 1.0}
"""Added to the denominators: one code for 8-bit images (0 blue in a dark pixel)."""


def as_float_rgb(image: np.ndarray) -> np.ndarray:
    """An (h, w, 3) float32 view of an RGB image (uint8, uint16 or float); extra bands dropped.

    Raises
    ------
    ValueError
        If the array is not (h, w, >= 3).
    """
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] < 3:
        raise ValueError(f"expected an RGB image of shape (h, w, 3), got {a.shape}")
    return a[..., :3].astype(np.float32, copy=False)


def rbr(image: np.ndarray, *, encoding: Encoding = "display") -> np.ndarray:
    """Red-blue ratio R / B [1], (h, w) float32 (section 4.2.1); NaN where B is missing."""
    x = as_float_rgb(image)
    eps = np.float32(_EPS[encoding])
    with np.errstate(invalid="ignore", divide="ignore"):
        return (x[..., 0] + eps) / (x[..., 2] + eps)


def nrbr(image: np.ndarray, *, encoding: Encoding = "display") -> np.ndarray:
    """Normalised blue-red ratio (B - R) / (B + R) [1] (Li et al. 2011), (h, w) float32.

    Clear sky is high (about 0.2-0.5 in 8-bit images), cloud near 0.
    """
    x = as_float_rgb(image)
    eps = np.float32(_EPS[encoding])
    with np.errstate(invalid="ignore", divide="ignore"):
        return (x[..., 2] - x[..., 0]) / (x[..., 2] + x[..., 0] + 2 * eps)


def saturation(image: np.ndarray, *, encoding: Encoding = "display") -> np.ndarray:
    """HSV-style saturation of eq. 4.1, ``1 - 3 min(R, G, B) / (R + G + B)`` [1], (h, w)."""
    x = as_float_rgb(image)
    eps = np.float32(_EPS[encoding])
    with np.errstate(invalid="ignore", divide="ignore"):
        return 1.0 - 3.0 * x.min(axis=2) / (x.sum(axis=2) + eps)


def local_mean(x: np.ndarray, size: int) -> np.ndarray:
    """Box mean over ``size`` x ``size`` pixels (reflected borders; NaN treated as 0 weight)."""
    import cv2

    x = np.asarray(x, dtype=np.float32)
    ok = np.isfinite(x).astype(np.float32)
    s = cv2.blur(np.where(ok > 0, x, 0).astype(np.float32), (size, size),
                 borderType=cv2.BORDER_REFLECT)
    n = cv2.blur(ok, (size, size), borderType=cv2.BORDER_REFLECT)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 1e-3, s / n, np.nan).astype(np.float32)


def local_texture(x: np.ndarray, *, size: int = 5) -> np.ndarray:
    """Local coefficient of variation std / mean of ``x`` over ``size`` x ``size`` [1]."""
    m = local_mean(x, size)
    m2 = local_mean(np.asarray(x, dtype=np.float32) ** 2, size)
    with np.errstate(invalid="ignore", divide="ignore"):
        sd = np.sqrt(np.maximum(m2 - m * m, 0.0))
        return (sd / np.maximum(np.abs(m), 1e-6)).astype(np.float32)


FEATURE_NAMES = ("rbr", "nrbr", "saturation", "intensity_rel", "bg", "texture",
                 "rbr_local", "rbr_rel", "intensity_local_rel", "nrbr_hyta", "nrbr_spread")
"""Names of the geometry-free colour and texture features of :func:`colour_features`."""


def colour_features(image: np.ndarray, sky: np.ndarray | None = None, *,
                    encoding: Encoding = "display", texture_px: int = 5,
                    context_px: int = 15) -> np.ndarray:
    """The geometry-free feature stack of the learned classifier, (h, w, 11) float32.

    In :data:`FEATURE_NAMES` order: ``rbr``, ``nrbr``, ``saturation`` (eq. 4.1),
    ``intensity_rel`` (intensity / median sky intensity), ``bg`` (B / G), ``texture`` (local
    coefficient of variation of intensity over ``texture_px``), ``rbr_local`` (RBR averaged over
    ``context_px``), ``rbr_rel`` (RBR minus the image's 5th-percentile sky RBR: how much redder
    than the bluest sky of this image) and ``intensity_local_rel`` (intensity over its
    ``context_px`` mean), ``nrbr_hyta`` (the normalised ratio minus the image's hybrid
    threshold of Li et al. 2011, :func:`skycast.detect.thresholds.hyta_threshold`) and
    ``nrbr_spread`` (the standard deviation of the normalised ratio over the sky, the same for
    every pixel: HYTA's unimodality statistic). Relative features make the stack independent
    of exposure and of camera-specific colour offsets, which matters for cameras never seen
    in training.

    Parameters
    ----------
    image : ndarray (h, w, 3)
    sky : ndarray (h, w) bool, optional
        Sky pixels (statistics are taken over them); default all pixels.
    """
    x = as_float_rgb(image)
    sky = np.ones(x.shape[:2], bool) if sky is None else np.asarray(sky, bool)
    eps = np.float32(_EPS[encoding])
    r, g, b = x[..., 0] + eps, x[..., 1] + eps, x[..., 2] + eps
    inten = (r + g + b) / 3.0
    ok = sky & np.isfinite(inten)
    med_i = float(np.median(inten[ok])) if ok.any() else 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        f_rbr = r / b
        f_nrbr = (b - r) / (b + r)
        f_sat = 1.0 - np.minimum(np.minimum(r, g), b) / inten
        f_bg = b / g
    p5 = float(np.nanpercentile(f_rbr[ok], 5)) if ok.any() else 0.0
    i_masked = np.where(ok, inten, np.nan)
    rbr_masked = np.where(ok, f_rbr, np.nan)
    out = np.empty(x.shape[:2] + (len(FEATURE_NAMES),), np.float32)
    out[..., 0] = f_rbr
    out[..., 1] = f_nrbr
    out[..., 2] = f_sat
    out[..., 3] = inten / max(med_i, 1e-12)
    out[..., 4] = f_bg
    out[..., 5] = local_texture(i_masked, size=texture_px)
    out[..., 6] = local_mean(rbr_masked, context_px)
    out[..., 7] = f_rbr - p5
    with np.errstate(invalid="ignore", divide="ignore"):
        out[..., 8] = inten / local_mean(i_masked, context_px)
    from skycast.detect.thresholds import hyta_threshold

    lam_ok = f_nrbr[ok & np.isfinite(f_nrbr)]
    t, spread = hyta_threshold(lam_ok) if lam_ok.size > 1 else (0.25, 0.0)
    out[..., 9] = f_nrbr - t
    out[..., 10] = spread
    return out


HDR_FEATURE_NAMES = FEATURE_NAMES + (
    "zenith_deg", "scattering_deg", "sun_zenith_deg", "lrbr_ring", "lint_ring", "lrbr_local5",
    "lrbr_ring15", "lint_ring15")
"""Names of the features of :func:`hdr_features`: the colour stack of :func:`colour_features`
(computed on linear radiance) followed by the geometry and the sun-ring references."""

RING_DEG = 10.0
"""Width of the scattering-angle rings of the per-image clear-sky references [deg]."""


def _ring_reference(value: np.ndarray, chi: np.ndarray, ok: np.ndarray, q: float,
                    *, min_pixels: int = 20) -> np.ndarray:
    """The ``q``-th percentile of ``value`` over the ``ok`` pixels of each :data:`RING_DEG`
    ring of scattering angle, as an (h, w) map (NaN in rings with under ``min_pixels``)."""
    out = np.full(value.shape, np.nan, np.float32)
    ring = np.floor(np.where(ok, chi, -1.0) / RING_DEG).astype(np.int64)
    for k in np.unique(ring[ok]):
        m = ring == k
        if np.count_nonzero(m) >= min_pixels:
            out[m] = np.percentile(value[m], q)
    return out


def hdr_features(image: np.ndarray, sky: np.ndarray | None, zenith_deg: np.ndarray,
                 azimuth_deg: np.ndarray, sun_zenith_deg: float, sun_azimuth_deg: float,
                 ) -> np.ndarray:
    """The feature stack of the HDR learned classifier, (h, w, 19) float32.

    In :data:`HDR_FEATURE_NAMES` order: the 11 features of :func:`colour_features` on the
    linear radiance; the pixel zenith angle, the scattering (sun-pixel) angle and the solar
    zenith angle [deg] (the variables of the clear-sky library, sections 4.2.2-4.2.3);
    ``lrbr_ring`` = ln RBR - ln RBR_ref and ``lint_ring`` = ln I - ln I_ref, where the
    references are the 5th-percentile RBR and the 10th-percentile intensity of the image's
    sky pixels in the same :data:`RING_DEG` ring of scattering angle (the bluest, darkest sky
    at the same distance from the sun: a clear-sky reference taken from the image itself, so
    that no library is needed); ``lrbr_local5`` (ln of RBR averaged over 5 px) and
    ``lrbr_ring15`` / ``lint_ring15`` (the ring features averaged over 15 px), which lift
    faint veils above the per-pixel noise. Radiance may be in any linear unit: every
    brightness feature is a ratio.

    Parameters
    ----------
    image : ndarray (h, w, 3)
        Linear radiance, NaN for missing pixels.
    sky : ndarray (h, w) bool, optional
    zenith_deg, azimuth_deg : ndarray (h, w)
        Pixel view directions [deg] (NaN outside the sky).
    sun_zenith_deg, sun_azimuth_deg : float
        Sun position [deg].
    """
    x = as_float_rgb(image)
    sky = np.isfinite(x).all(axis=2) if sky is None else np.asarray(sky, bool)
    f = colour_features(x, sky, encoding="linear")
    zen = np.asarray(zenith_deg, np.float32)
    chi = scattering_angle_deg(zen, azimuth_deg, sun_zenith_deg,
                               sun_azimuth_deg).astype(np.float32)
    eps = np.float32(_EPS["linear"])
    inten = x.mean(axis=2) + eps
    ok = sky & np.isfinite(f[..., 0]) & np.isfinite(chi) & np.isfinite(inten)
    with np.errstate(invalid="ignore", divide="ignore"):
        lr = np.log(np.maximum(f[..., 0], 1e-3))
        li = np.log(np.maximum(inten, 1e-12))
    lr_ring = lr - _ring_reference(lr, chi, ok, 5.0)
    li_ring = li - _ring_reference(li, chi, ok, 10.0)
    out = np.empty(x.shape[:2] + (len(HDR_FEATURE_NAMES),), np.float32)
    n = len(FEATURE_NAMES)
    out[..., :n] = f
    out[..., n] = zen
    out[..., n + 1] = chi
    out[..., n + 2] = np.float32(sun_zenith_deg)
    out[..., n + 3] = lr_ring
    out[..., n + 4] = li_ring
    with np.errstate(invalid="ignore", divide="ignore"):
        out[..., n + 5] = np.log(np.maximum(local_mean(np.where(ok, f[..., 0], np.nan), 5),
                                            1e-3))
    out[..., n + 6] = local_mean(np.where(ok, lr_ring, np.nan), 15)
    out[..., n + 7] = local_mean(np.where(ok, li_ring, np.nan), 15)
    return out
