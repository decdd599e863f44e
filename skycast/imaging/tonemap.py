"""Tone-mapped 8-bit previews of HDR images for quick looks (seed section 2.4.2).

The USI uploads small, full-colour previews "tonemapped to 8 bits per color channel" as a system
heartbeat, because the raw 16-bit composite "appears very dark except for the sun". Three
operators are offered (``method=``):

``reinhard``
    Reinhard et al. (2002) global operator on luminance: ``L = key * Y / Y_logmean``,
    ``L_d = L (1 + L / L_white^2) / (1 + L)``, colours scaled by ``L_d / Y``, then sRGB encoding.
``log``
    ``log1p(x / x_ref) / log1p(x_max / x_ref)`` per channel with ``x_ref`` a low percentile, then
    8-bit; keeps the sun and dark cloud bases visible.
``gamma``
    Linear scaling to a high percentile, clipping, gamma 1/2.2.

NaN pixels are shown black.
"""

from __future__ import annotations

import cv2
import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_rgb
from skycast.registry import Registry, UnknownMethodError

__all__ = ["preview", "resize_for_preview"]

_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)  # Rec. 709 / sRGB primaries


def resize_for_preview(rgb, size) -> np.ndarray:
    """Area-averaged downsampling (in linear radiance) to ``size``.

    ``size`` is None (keep), an int (longest side [px]) or a (width, height) pair.
    """
    x = check_rgb(rgb, source="preview").astype(np.float32, copy=False)
    if size is None:
        return x
    h, w = x.shape[:2]
    if isinstance(size, (int, np.integer)):
        if size < 1:
            raise BadInputError("preview", f"size must be positive, got {size}")
        f = size / max(h, w)
        new = (max(1, round(w * f)), max(1, round(h * f)))
    else:
        try:
            new = (int(size[0]), int(size[1]))
        except (TypeError, ValueError, IndexError):
            raise BadInputError("preview", f"size {size!r} must be an int or (width, height)") from None
        if min(new) < 1:
            raise BadInputError("preview", f"size {size!r} must be positive")
    if new == (w, h):
        return x
    if np.isnan(x.min()):  # fast check; NaN would spread through the area average
        x = np.nan_to_num(x, nan=0.0)
    interp = cv2.INTER_AREA if new[0] <= w else cv2.INTER_LINEAR
    return cv2.resize(x, new, interpolation=interp)


TONEMAPS: Registry = Registry("tonemap", "tone-mapping operator")
"""Tone-mapping operators of :func:`preview` by name: ``op(x, y, pos, *, key,
white_percentile) -> (h, w, 3)`` in [0, 1] from linear RGB ``x`` (>= 0, finite), its luminance
``y`` and the positive luminances ``pos``."""


@TONEMAPS.register("reinhard")
def _reinhard(x, y, pos, *, key: float, white_percentile: float) -> np.ndarray:
    """Reinhard et al. (2002) global operator with a burn-out white, sRGB-encoded."""
    ylog = float(np.exp(np.mean(np.log(pos))))
    lum = key * y / ylog
    l_white = max(float(np.percentile(lum[y > 0], white_percentile)), 1e-6)
    ld = lum * (1 + lum / l_white**2) / (1 + lum)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(y > 0, ld / y, 0)
    return _srgb_encode(x * ratio[..., None])


@TONEMAPS.register("log")
def _log(x, y, pos, *, key: float, white_percentile: float) -> np.ndarray:
    """Logarithmic scale from the 1st percentile of luminance to the white percentile."""
    ref = max(float(np.percentile(pos, 1.0)), 1e-12)
    top = max(float(np.percentile(x[x > 0], white_percentile)), ref * 1.0001)
    return np.log1p(x / ref) / np.log1p(top / ref)


@TONEMAPS.register("gamma")
def _gamma(x, y, pos, *, key: float, white_percentile: float) -> np.ndarray:
    """Gamma 1/2.2 of the radiance scaled to the white percentile of luminance."""
    top = max(float(np.percentile(pos, white_percentile)), 1e-12)
    return np.power(np.clip(x / top, 0, 1), 1 / 2.2)


def _srgb_encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def preview(
    rgb,
    *,
    size=None,
    method: str = "reinhard",
    key: float = 0.18,
    white_percentile: float = 99.9,
) -> np.ndarray:
    """8-bit tone-mapped preview of a linear HDR RGB image.

    Parameters
    ----------
    rgb : (H, W, 3) float, linear radiance [any unit]
    size : None, int (longest side [px]) or (width, height) of the preview
    method : {'reinhard', 'log', 'gamma'}
    key : Reinhard's key value (mid-grey of the scene) for ``reinhard``
    white_percentile : percentile of luminance mapped to white (``reinhard``: L_white;
        ``gamma``: the scaling reference; ``log``: the top of the scale)

    Returns
    -------
    (h, w, 3) uint8 sRGB-like image.

    References
    ----------
    Reinhard, E., Stark, M., Shirley, P. and Ferwerda, J. (2002), Photographic tone reproduction
    for digital images, ACM Trans. Graph. 21(3), 267-276, doi:10.1145/566654.566575.
    """
    x = resize_for_preview(rgb, size)
    x = np.where(np.isfinite(x), x, 0).astype(np.float32)
    x = np.clip(x, 0, None)
    y = x @ _LUMA
    pos = y[y > 0]
    if pos.size == 0:
        return np.zeros(x.shape, np.uint8)
    try:
        op = TONEMAPS.get(method)
    except UnknownMethodError as exc:
        raise BadInputError("preview", f"unknown method {method!r}; use one of "
                            f"{', '.join(TONEMAPS.names())}") from exc
    out = op(x, y, pos, key=key, white_percentile=white_percentile)
    return np.rint(np.clip(out, 0, 1) * 255).astype(np.uint8)
