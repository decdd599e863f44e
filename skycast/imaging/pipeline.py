"""One-call processing of exposure brackets into HDR RGB radiance (seed chapter 2).

:func:`process_raw_bracket` is the USI chain for linear raw Bayer frames: dark subtraction
(eq. 2.3), flat-field / PRNU correction (eq. 2.2, M = 1), the HDR composite of sec. 2.5.5 on the
mosaic, bilinear demosaicing (sec. 2.4.1) and the colour-correction matrix (sec. 2.5.8).

:func:`process_jpeg_bracket` is the chain for non-linear 8-bit brackets (e.g. WAHRSIS): recover
the camera response (Debevec and Malik 1997) unless given, then merge in radiance.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.imaging.color import apply_ccm
from skycast.imaging.demosaic import demosaic
from skycast.imaging.hdr import composite_linear
from skycast.imaging.response import merge_radiance, recover_response

__all__ = ["process_raw_bracket", "process_jpeg_bracket"]


def process_raw_bracket(
    frames,
    exposure_times_s,
    *,
    bayer_pattern: str,
    full_scale: float,
    window: Sequence[float] = (0.1, 0.9),
    dark=None,
    flat=None,
    ccm=None,
    method: str = "auto",
) -> np.ndarray:
    """Raw 12-bit (or other linear) Bayer bracket -> HDR RGB radiance [counts].

    Parameters
    ----------
    frames : (n, H, W) uint16 raw CFA counts, shortest exposure first
    exposure_times_s : n strictly increasing integration times [s]
    bayer_pattern : {'RGGB', 'BGGR', 'GRBG', 'GBRG'} colours of the top-left 2x2 tile
    full_scale : largest raw count (4095 for 12-bit)
    window : linear fraction of full scale used in the composite (seed: 0.1, 0.9)
    dark : None, scalar, (H, W) or (n, H, W) dark frame(s) [counts] (eq. 2.3)
    flat : None, scalar, (H, W) or (n, H, W) relative gain [1] (eq. 2.2 with M = 1)
    ccm : None or (3, 3) colour-correction matrix (sec. 2.5.8), applied after demosaicing
    method : composite implementation, see :func:`skycast.imaging.hdr.composite_linear`

    Returns
    -------
    (H, W, 3) float32 RGB: dark-corrected signal scaled to the longest exposure [counts],
    proportional to scene radiance. Pixels without any exposure in the window take the
    fallbacks of :mod:`skycast.imaging.hdr`: the saturated sun gets the shortest exposure's
    scaled value (a finite lower bound, the brightest value in the image), pixels below the
    window everywhere the longest exposure's value. No NaN arises from raw integer frames.

    Raises
    ------
    BadInputError
        Wrong shapes, dtype, bit depth, missing or unsorted exposures, bad references.
    """
    hdr, _ = composite_linear(
        frames, exposure_times_s, full_scale=full_scale, window=window, dark=dark, flat=flat,
        method=method,
    )
    rgb = demosaic(hdr, bayer_pattern)
    if ccm is not None:
        rgb = apply_ccm(rgb, ccm)
    return rgb


def process_jpeg_bracket(
    images,
    exposure_times_s,
    *,
    response=None,
    window: Sequence[float] = (0.0, 1.0),
    smoothness: float = 10.0,
    n_samples: int = 256,
) -> np.ndarray:
    """8-bit RGB bracket (JPEG) -> relative HDR radiance (Debevec and Malik 1997).

    Parameters
    ----------
    images : (n, H, W, 3) uint8 or list of (H, W, 3) uint8, RGB order, shortest exposure first
    exposure_times_s : n strictly increasing exposure times [s]
    response : (256, 3) log inverse response g; None recovers it from this bracket with
        :func:`skycast.imaging.response.recover_response` (``smoothness``, ``n_samples``)
    window : fractions of 255 bounding the hat weight

    Returns
    -------
    (H, W, 3) float32 relative radiance (see :func:`skycast.imaging.response.merge_radiance`
    for units and for the saturated-sun fallback).
    """
    if response is None:
        response = recover_response(
            images, exposure_times_s, smoothness=smoothness, n_samples=n_samples, window=window
        )
    return merge_radiance(images, exposure_times_s, response, window=window)
