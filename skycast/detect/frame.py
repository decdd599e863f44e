"""The per-image step of every mode: radiance + camera + instrument -> classes, sky mask,
red-blue ratio field, cloud fraction and cloud map (seed chapter 4).

Archive detection, motion, the forecast inputs, the folder forecast, the nightly run, the
instrument comparison and the detection report all classify an image through
:func:`detect_frame`, so an improvement of the step reaches every mode at once and folder mode
and archive mode are one forecaster. Its parts, in order:

1. **Night** (optional, ``night_level``): a frame whose median sky value is below
   ``night_level`` of full scale (8 % by default, :data:`NIGHT_LEVEL`, on 8-bit display
   images) is not classified (:attr:`FrameResult.night`).
2. **Sky mask**: the static sky (the caller's ``sky``: inside the image circle, not obstructed)
   or, without one, the sky found from the image itself
   (:func:`skycast.detect.sky_region.find_sky_region`); pixels with a missing (non-finite)
   value left out; with solar geometry and ``shadowband=True`` (a TSI) the shadowband strip at
   the sun's azimuth left out (:func:`shadowband_pixels`, seed section 2.2.2); without solar
   geometry and with ``sun_px_per_deg`` (folder mode), the sun disc and glare found in the
   image left out (:func:`skycast.detect.sky_region.find_sun_mask`).
3. **Classes**: the registered detection method (:func:`skycast.detect.interface.detect`,
   which marks the sun disc 255 when geometry is given).
4. **Red-blue ratio field**: :func:`red_blue_ratio` on the pixels that were classified (NaN
   elsewhere), the field the motion stage matches.
5. **Cloud fraction**: :func:`skycast.detect.interface.cloud_fraction` of the classes (thin
   plus thick over the classified pixels).
6. **Maps** (optional, ``projector``): the classes (nearest cell) and the ratio field on the
   cloud-layer grid (eq. 6.1).

The red-blue ratio is defined once, here: ``(R + eps) / (B + eps)`` with ``eps`` one code of an
8-bit display image (1.0) or 1e-6 of linear radiance (the detection stage's definition,
:func:`skycast.detect.features.rbr`, on which its thresholds were set); NaN where a band is
missing.

References
----------
Urquhart, B. (2014), sections 2.2.2 (the shadowband), 4.2.1 (the red-blue ratio), 4.3 and
eq. 6.1 (the cloud map).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skycast.detect.interface import (
    DEFAULT_METHOD,
    NOT_SKY,
    SolarGeometry,
    cloud_fraction,
    detect,
)
from skycast.detect.sky_region import SHADOWBAND_HALF_WIDTH_DEG

__all__ = ["FrameResult", "detect_frame", "red_blue_ratio", "is_night", "shadowband_pixels",
           "NIGHT_LEVEL", "SHADOWBAND_HALF_WIDTH_DEG"]

NIGHT_LEVEL = 0.08
"""Median sky value (fraction of full scale, 255 for display images) below which a frame is
night and is not classified."""


def red_blue_ratio(image: np.ndarray, *, encoding: str = "display") -> np.ndarray:
    """Red-blue ratio ``(R + eps) / (B + eps)`` [1], (h, w) float32 (module docstring).

    Parameters
    ----------
    image : ndarray (h, w, >= 3)
        RGB image: 8-bit display codes (``encoding="display"``) or linear radiance.
    encoding : {"display", "linear"}
        ``eps`` is 1.0 (one display code) or 1e-6 (linear radiance).

    References
    ----------
    Urquhart, B. (2014), section 4.2.1; Long, C. N. et al. (2006), J. Atmos. Oceanic Technol.
    23, 633-652, doi:10.1175/JTECH1875.1.
    """
    from skycast.detect.features import rbr

    return rbr(image, encoding=encoding)


def is_night(image: np.ndarray, sky: np.ndarray, *, level: float = NIGHT_LEVEL,
             full_scale: float = 255.0) -> bool:
    """Whether the median of the mean of R, G, B over ``sky`` is below ``level * full_scale``
    (no sky pixel counts as night)."""
    sky = np.asarray(sky, bool)
    if not sky.any():
        return True
    grey = np.asarray(image)[..., :3].mean(axis=2)
    return bool(float(np.median(grey[sky])) < level * full_scale)


def shadowband_pixels(geometry: SolarGeometry, *,
                      half_width_deg: float = SHADOWBAND_HALF_WIDTH_DEG) -> np.ndarray:
    """(h, w) bool: the pixels behind a TSI's shadowband at the image's sun azimuth
    (:func:`skycast.detect.sky_region.shadowband_mask`, seed section 2.2.2)."""
    from skycast.detect.sky_region import shadowband_mask

    return shadowband_mask(geometry.zenith_deg, geometry.azimuth_deg,
                           float(geometry.sun_azimuth_deg), half_width_deg=half_width_deg)


@dataclass(frozen=True)
class FrameResult:
    """What the per-image step gives (module docstring).

    Attributes
    ----------
    night : bool
        The frame was night (step 1): nothing else is set (classes all 255, NaN fractions).
    classes : ndarray (h, w) uint8
        0 clear, 1 thin, 2 thick, 255 not sky / not classified.
    sky_mask : ndarray (h, w) bool
        The pixels handed to the method (step 2).
    ratio : ndarray (h, w) float32 or None
        Red-blue ratio of the classified pixels, NaN elsewhere (step 4; None when not asked
        for).
    cloud_fraction : dict
        ``total``, ``thin``, ``thick``, ``clear`` [1] of the classified pixels (NaN: none).
    sun_xy_px : tuple or None
        The sun found in the image (folder mode), else None.
    cloud_map, ratio_map : ndarray or None
        Classes (nearest cell, uint8) and ratio (float32, NaN outside) on the projector's
        grid, when a projector was given.
    """

    night: bool
    classes: np.ndarray
    sky_mask: np.ndarray
    ratio: np.ndarray | None
    cloud_fraction: dict[str, float]
    sun_xy_px: tuple[float, float] | None = None
    cloud_map: np.ndarray | None = None
    ratio_map: np.ndarray | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def total_cloud_fraction(self) -> float:
        """Thin plus thick cloud over the classified pixels [1] (NaN: none)."""
        return float(self.cloud_fraction["total"])


def detect_frame(radiance: np.ndarray, *, encoding: str = "display",
                 sky: np.ndarray | None = None, geometry: SolarGeometry | None = None,
                 method: str = DEFAULT_METHOD, method_options: dict[str, Any] | None = None,
                 shadowband: bool = False, sun_px_per_deg: float | None = None,
                 night_level: float | None = None, projector=None,
                 ratio: bool = True) -> FrameResult:
    """Classify one image (module docstring, steps 1-6).

    Parameters
    ----------
    radiance : ndarray (h, w, >= 3)
        The image: 8-bit display codes or linear radiance (the archive's ``image *
        scale_factor``, NaN missing). Extra bands are ignored.
    encoding : {"display", "linear"}
        What the values are (the archive records it per image,
        :meth:`skycast.storage.archive.Archive.image_encoding`).
    sky : ndarray (h, w) bool, optional
        Static sky mask; None: found from the image.
    geometry : SolarGeometry, optional
        Per-pixel view directions and the sun's position (a calibrated camera); methods that
        need it (``csl``) refuse to run without.
    method : str
        A registered detection method (:mod:`skycast.detect.interface`).
    method_options : dict, optional
        Keyword options of the method (for ``csl``: ``library``).
    shadowband : bool
        Leave out the shadowband strip (a TSI); needs ``geometry``.
    sun_px_per_deg : float, optional
        Without geometry: find the sun disc and glare in the image and leave them out (image
        scale [px deg-1], e.g. the sky circle's radius / 90).
    night_level : float, optional
        Night threshold (step 1) as a fraction of full scale (display images); None: no test.
    projector : skycast.motion.cloudmap.CloudMapProjector, optional
        Maps the classes and ratio onto the cloud layer.
    ratio : bool
        Compute the red-blue ratio field (step 4); False (the archive detection, which stores
        the classes only) leaves :attr:`FrameResult.ratio` None.

    Returns
    -------
    FrameResult
    """
    img = np.asarray(radiance)
    h, w = img.shape[:2]
    rgb = img[..., :3]
    if sky is None:
        from skycast.detect.sky_region import find_sky_region

        sky = find_sky_region(rgb, encoding=encoding).sky
    ok = np.asarray(sky, bool)
    if night_level is not None and is_night(rgb, ok, level=night_level):
        return FrameResult(True, np.full((h, w), NOT_SKY, np.uint8), np.zeros((h, w), bool),
                           np.full((h, w), np.nan, np.float32), cloud_fraction(
                               np.full((h, w), NOT_SKY, np.uint8)))
    if np.issubdtype(rgb.dtype, np.floating):  # band by band (no strided reduction)
        for b in range(rgb.shape[2]):
            ok = ok & np.isfinite(rgb[..., b])
    sun_xy = None
    if geometry is not None:
        if shadowband:
            ok = ok & ~shadowband_pixels(geometry)
    elif sun_px_per_deg is not None:
        from skycast.detect.sky_region import find_sun_mask

        sun_xy, sun = find_sun_mask(rgb, ok, px_per_deg=sun_px_per_deg, encoding=encoding)
        ok = ok & ~sun
    cls = detect(rgb, method, sky=ok, encoding=encoding, geometry=geometry,
                 **(method_options or {}))
    rfield = None
    if ratio or projector is not None:
        rfield = red_blue_ratio(rgb, encoding=encoding).astype(np.float32, copy=False)
        np.putmask(rfield, ~ok | (cls == NOT_SKY), np.float32(np.nan))  # a new array: in place
    cmap = rmap = None
    if projector is not None:
        cmap = projector.to_map(cls, nearest=True)
        rmap = projector.to_map(rfield)
    return FrameResult(False, cls, ok, rfield if ratio else None, cloud_fraction(cls), sun_xy,
                       cmap, rmap)
