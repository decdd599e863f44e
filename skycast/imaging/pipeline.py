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

__all__ = ["process_raw_bracket", "process_jpeg_bracket", "process_capture", "noise_bounded_codes"]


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
    (H, W, 3) float32 RGB: signal scaled to the longest exposure [counts], with the dark level
    removed when ``dark`` is given (without it the bias is scaled along with the signal),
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


def process_capture(
    frames: Sequence[np.ndarray],
    exposure_times_s: Sequence[float],
    inst,
    *,
    image_shape: tuple[int, int],
    preview_shape: tuple[int, int],
    dark: np.ndarray | None = None,
    flat: np.ndarray | None = None,
) -> tuple[np.ndarray, float, np.ndarray, str]:
    """One capture of an instrument -> stored codes, scale, preview and the method used.

    The choice of chain follows the instrument (seed chapter 2): raw Bayer frames (``usi`` or a
    ``bayer_pattern``) go through :func:`process_raw_bracket` with the instrument's linear
    window, references and colour matrix, then are block-averaged to ``image_shape`` when that
    is smaller (a reduced archive); 8-bit brackets through :func:`process_jpeg_bracket`; a single
    8-bit image is stored as it is.

    Parameters
    ----------
    frames : list of (H, W) raw or (H, W, 3) uint8 frames, shortest exposure first
    exposure_times_s : exposure times [s] (empty for single frames)
    inst : :class:`skycast.config.InstrumentConfig`
    image_shape, preview_shape : (height, width) of the stored image and preview [px]
    dark, flat : references (eq. 2.3, 2.4) for raw frames, or None

    Returns
    -------
    codes : (h, w, 3) uint16; scale : float (radiance = codes * scale); preview : (ph, pw, 3)
    uint8; method : ``raw-hdr``, ``raw-single``, ``jpeg-debevec-malik`` or ``single-8bit``.
    """
    import cv2

    from skycast.imaging import encode, tonemap

    ph, pw = preview_shape
    if inst.kind == "usi" or inst.bayer_pattern is not None:
        rad = process_raw_bracket(
            np.stack(frames), tuple(exposure_times_s) or (1.0,), bayer_pattern=inst.bayer_pattern,
            full_scale=inst.full_scale, window=inst.linear_window, dark=dark, flat=flat,
            ccm=inst.color_correction_matrix)
        method = "raw-hdr" if len(frames) > 1 else "raw-single"
        native_w = rad.shape[1]
        if rad.shape[:2] != tuple(image_shape):  # a reduced archive: block-average the radiance
            rad = cv2.resize(rad, (image_shape[1], image_shape[0]), interpolation=cv2.INTER_AREA)
        if inst.quantisation is not None:
            codes, scale = noise_bounded_codes(
                rad, tuple(exposure_times_s) or (1.0,), inst.quantisation,
                full_scale=inst.full_scale, window=inst.linear_window,
                bayer_pattern=inst.bayer_pattern, reduction=native_w / rad.shape[1])
            prev = tonemap.preview(rad, size=(pw, ph))
            if prev.shape[:2] != (ph, pw):
                prev = cv2.resize(prev, (pw, ph), interpolation=cv2.INTER_AREA)
            return codes, float(scale), prev, method + "+noise-bounded"
    elif len(frames) > 1:
        rad = process_jpeg_bracket(frames, exposure_times_s)
        method = "jpeg-debevec-malik"
    else:
        img = frames[0]
        prev = cv2.resize(img, (pw, ph), interpolation=cv2.INTER_AREA)
        return img.astype(np.uint16), 1.0, prev, "single-8bit"
    codes, scale = encode.to_uint16(rad)
    prev = tonemap.preview(rad, size=(pw, ph))
    if prev.shape[:2] != (ph, pw):
        prev = cv2.resize(prev, (pw, ph), interpolation=cv2.INTER_AREA)
    return codes, float(scale), prev, method


def noise_bounded_codes(rad, exposure_times_s, quantisation, *, full_scale: float,
                        window=(0.1, 0.9), bayer_pattern: str | None = "RGGB",
                        reduction: float = 1.0):
    """HDR radiance -> uint16 codes rounded within the shot noise (:mod:`skycast.imaging.
    quantise`, seed eq. 2.7) with the sensor figures of ``quantisation``
    (:class:`skycast.config.QuantisationConfig`); returns ``(codes, scale)`` as
    :func:`skycast.imaging.encode.to_uint16` does."""
    from skycast.imaging import encode, quantise

    codes, scale = encode.to_uint16(rad)
    lut = quantise.code_noise_counts(
        scale, exposure_times_s, full_scale=full_scale, window=window,
        bias_counts=quantisation.bias_counts, gain_counts_per_e=quantisation.gain_counts_per_e,
        read_noise_counts=quantisation.read_noise_counts)
    steps = quantise.noise_bounded_steps(codes, scale, lut,
                                         noise_fraction=quantisation.noise_fraction,
                                         bayer_pattern=bayer_pattern, reduction=reduction)
    return quantise.quantise_to_steps(codes, steps), scale
