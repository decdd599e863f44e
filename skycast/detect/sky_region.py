"""Which pixels of an image are sky, found from the image itself (no calibration, no clock).

For users who have only a folder of images from an unknown camera, :func:`find_sky_region`
decides whether an image is a whole fisheye frame (a bright circle of sky on a dark lens
surround) or a cropped sky patch (sky up to every border), and marks what is not sky:

1. **frame or patch**: the four corners of a fisheye frame lie outside the image circle and are
   nearly black; a patch's corners are sky. An image is a frame when the corners' median
   intensity is below ``corner_ratio`` (default 0.12) of the central region's median and they
   are flat (low spread).
2. **sky circle** (frames only): the bright region (above a fifth of the central median, or 12
   codes) is cleaned by a morphological opening, its largest component taken, and the smallest
   circle enclosing it found (OpenCV ``minEnclosingCircle``); the circle is shrunk by 1.5 % of
   its radius to leave the lens rim out. The same circle as a Hough transform would give
   (:func:`skycast.camera.calibrate.hough_image_circle`) but robust to obstructions that
   break the circle's edge.
3. **sun**: :func:`skycast.camera.sun.detect_sun` inside the sky; when it is accepted, the
   saturated glare region connected to it and a disc of ``sun_radius_deg`` (default 3 deg,
   with the circle radius taken as 90 deg of field) around it are not sky.
4. **obstructions** (frames only): pixels in the outer part of the circle (beyond 55 % of the
   radius, i.e. zenith angles above about 50 deg) that are much darker than the sky (below
   ``dark_ratio`` = 0.3 of its median intensity) and connected to the circle's rim: buildings,
   masts and trees seen against the sky near the horizon.

Limits: a bright obstruction (a white wall) is not found; a night or very dark image may be
taken for a frame with no sky; a shadowband (TSI) is dark and reaches the rim, so it is found
as an obstruction only where it is darker than ``dark_ratio`` of the sky. Pass an explicit mask
(``skycast detect-folder --sky-mask``) for such cameras.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.errors import BadInputError

__all__ = ["SkyRegion", "find_sky_region", "shadowband_mask", "is_fisheye_frame", "find_sky_circle",
           "find_sun_mask", "find_obstructions", "circle_mask"]

_WORK_PX = 600
"""Longest side of the downsampled copy the region finder works on [px]."""


@dataclass
class SkyRegion:
    """Where the sky is in one image.

    Attributes
    ----------
    kind : {"fisheye", "patch"}
    sky : ndarray (h, w) bool
        Pixels to classify: inside the circle (frames), not obstructed, not the sun.
    circle_center_xy_px : (x, y) [px] or None
        Centre of the sky circle of a fisheye frame (x = column, y = row).
    circle_radius_px : float or None
        Radius of the sky circle (taken as the 90 deg circle) [px].
    sun_xy_px : (x, y) [px] or None
        Sun centre when the sun was found.
    sun_mask, obstruction_mask : ndarray (h, w) bool
        The pixels removed as sun disc / glare and as obstructions.
    notes : list of str
        What was decided and why (for logs and reports).
    """

    kind: str
    sky: np.ndarray
    circle_center_xy_px: tuple[float, float] | None
    circle_radius_px: float | None
    sun_xy_px: tuple[float, float] | None
    sun_mask: np.ndarray
    obstruction_mask: np.ndarray
    notes: list[str] = field(default_factory=list)

    @property
    def circle(self) -> tuple[float, float, float] | None:
        """(x, y, radius) [px] of the sky circle, or None (a patch)."""
        if self.circle_center_xy_px is None:
            return None
        return (*self.circle_center_xy_px, float(self.circle_radius_px))

    @property
    def sun_xy(self) -> tuple[float, float] | None:
        """Alias of :attr:`sun_xy_px`."""
        return self.sun_xy_px


def _small_rgb(image: np.ndarray, longest: int) -> tuple[np.ndarray, float]:
    """A copy with the longest side at most ``longest`` px (area-averaged), float32, and the
    scale factor (full-resolution px per small px)."""
    import cv2

    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] < 3:
        raise BadInputError("image", f"expected an RGB image (h, w, 3), got shape {a.shape}")
    a = a[..., :3]
    h, w = a.shape[:2]
    s = max(h, w) / longest
    if a.dtype == np.float64 or a.dtype == np.float16:
        a = a.astype(np.float32)
    if s > 1:
        if a.dtype.kind == "f":
            a = np.nan_to_num(a, nan=0.0)
        a = cv2.resize(np.ascontiguousarray(a), (max(1, round(w / s)), max(1, round(h / s))),
                       interpolation=cv2.INTER_AREA)
    else:
        s = 1.0
    a = a.astype(np.float32)
    return (np.nan_to_num(a, nan=0.0) if a.dtype.kind == "f" else a), s


def _grey_small(image: np.ndarray) -> tuple[np.ndarray, float]:
    a, s = _small_rgb(image, _WORK_PX)
    return a.mean(axis=2), s


def circle_mask(shape: tuple[int, int], circle: tuple[float, float, float]) -> np.ndarray:
    """(h, w) bool: pixel centres within ``circle`` = (x, y, radius) [px]."""
    h, w = shape
    x0, y0, r = circle
    yy, xx = np.ogrid[0:h, 0:w]
    return (xx - x0) ** 2 + (yy - y0) ** 2 <= r * r


def is_fisheye_frame(image: np.ndarray, *, corner_ratio: float = 0.12) -> bool:
    """Whether ``image`` is a whole fisheye frame (dark corners) rather than a sky patch."""
    g, _ = _grey_small(image)
    return _is_frame(g, corner_ratio)


def _is_frame(g: np.ndarray, corner_ratio: float) -> bool:
    h, w = g.shape
    c = max(2, int(0.06 * min(h, w)))
    corners = [g[:c, :c], g[:c, -c:], g[-c:, :c], g[-c:, -c:]]
    centre = g[h // 3: 2 * h // 3, w // 3: 2 * w // 3]
    cm = float(np.median(centre))
    if cm <= 0:
        return False
    dark = [float(np.median(q)) < corner_ratio * cm and float(np.percentile(q, 90)) <
            2.5 * corner_ratio * cm for q in corners]
    return sum(dark) >= 3


def find_sky_circle(image: np.ndarray, *, shrink: float = 0.015
                    ) -> tuple[float, float, float]:
    """The sky circle (x, y, radius) [px] of a fisheye frame (module docstring, step 2)."""
    g, s = _grey_small(image)
    return _circle_small(g, s, shrink)


def _circle_small(g: np.ndarray, s: float, shrink: float) -> tuple[float, float, float]:
    import cv2

    h, w = g.shape
    centre = g[h // 3: 2 * h // 3, w // 3: 2 * w // 3]
    thr = max(0.2 * float(np.median(centre)), min(12.0, 0.5 * float(np.median(centre))))
    m = (g > thr).astype(np.uint8)
    k = max(3, int(0.01 * max(h, w)) | 1)
    m = cv2.morphologyEx(m, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n < 2:
        raise BadInputError("image", "no bright sky region found (a night or blank image?)")
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    pts = np.column_stack(np.nonzero(lab == big)[::-1]).astype(np.float32)  # (x, y)
    hull = cv2.convexHull(pts)
    (cx, cy), r = cv2.minEnclosingCircle(hull)
    # back to full-resolution pixel centres
    cx = (cx + 0.5) * s - 0.5
    cy = (cy + 0.5) * s - 0.5
    r = (r + 0.5) * s * (1.0 - shrink)
    return float(cx), float(cy), float(r)


def find_sun_mask(image: np.ndarray, sky: np.ndarray, *, px_per_deg: float,
                  sun_radius_deg: float = 3.0, encoding: str = "display"
                  ) -> tuple[tuple[float, float] | None, np.ndarray]:
    """Sun centre and the (h, w) bool mask of its disc and glare (module docstring, step 3)."""
    import cv2

    from skycast.camera.sun import detect_sun

    a = np.asarray(image)[..., :3]
    h, w = a.shape[:2]
    kind = "hdr" if encoding == "linear" else "jpeg"
    small, s = _small_rgb(a, 1200)  # the sun detector on at most 1200 px
    hs, ws = small.shape[:2]
    msk = ~sky if s == 1.0 else cv2.resize(
        (~sky).astype(np.uint8), (ws, hs), interpolation=cv2.INTER_NEAREST).astype(bool)
    if kind == "jpeg":
        small = np.clip(small, 0, 255)
    try:
        # a veiled or glary sun is still the sun to leave out: accept a low contrast score
        det = detect_sun(small, kind=kind, mask=msk, min_confidence=0.25)
    except BadInputError:
        return None, np.zeros((h, w), bool)
    if not det.ok:
        return None, np.zeros((h, w), bool)
    x = (det.x_px + 0.5) * s - 0.5
    y = (det.y_px + 0.5) * s - 0.5
    r = max(sun_radius_deg * px_per_deg, 2.0 * det.radius_px * s, 2.0)
    mask = circle_mask((h, w), (x, y, r))
    # the saturated glare connected to the sun (8-bit: all channels clipped), found on the
    # small copy and scaled back
    if kind == "jpeg":
        sat = (small.min(axis=2) >= 250).astype(np.uint8)
        ys, xs = int(np.clip(round(det.y_px), 0, hs - 1)), int(np.clip(round(det.x_px), 0, ws - 1))
        if sat[ys, xs]:
            _, lab = cv2.connectedComponents(sat, connectivity=8)
            glare = (lab == lab[ys, xs]).astype(np.uint8)
            if glare.sum() < 0.05 * max(1, (~msk).sum()):  # a saturated cloud deck is not glare
                k = max(3, int(0.01 * max(hs, ws)) | 1)
                glare = cv2.dilate(glare, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
                if s != 1.0:
                    glare = cv2.resize(glare, (w, h), interpolation=cv2.INTER_NEAREST)
                mask |= glare.astype(bool)
    return (float(x), float(y)), mask & sky


def find_obstructions(image: np.ndarray, circle: tuple[float, float, float], *,
                      dark_ratio: float = 0.3, inner_frac: float = 0.55) -> np.ndarray:
    """(h, w) bool: dark regions connected to the rim of the sky circle (module docstring)."""
    import cv2

    g, s = _grey_small(image)
    hs, ws = g.shape
    cx, cy, r = circle
    cs = ((cx + 0.5) / s - 0.5, (cy + 0.5) / s - 0.5, r / s)
    inside = circle_mask((hs, ws), cs)
    if not inside.any():
        return np.zeros(np.asarray(image).shape[:2], bool)
    med = float(np.median(g[inside]))
    yy, xx = np.ogrid[0:hs, 0:ws]
    rr = np.sqrt((xx - cs[0]) ** 2 + (yy - cs[1]) ** 2) / cs[2]
    dark = (inside & (g < dark_ratio * med) & (rr > inner_frac)).astype(np.uint8)
    n, lab = cv2.connectedComponents(dark, connectivity=8)
    rim = inside & (rr > 0.96)
    keep = np.unique(lab[rim & (lab > 0)])
    # a dark sliver along the rim only (the lens edge, a circle found a pixel too large) is
    # not an obstruction: keep the regions that reach inside 95 % of the radius
    if keep.size:
        inner = np.unique(lab[(rr < 0.95) & (lab > 0)])
        keep = np.intersect1d(keep, inner)
    small = np.isin(lab, keep) & (lab > 0)
    k = max(3, int(0.006 * max(hs, ws)) | 1)
    small = cv2.dilate(small.astype(np.uint8),
                       cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))).astype(bool)
    h, w = np.asarray(image).shape[:2]
    full = cv2.resize(small.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    return full.astype(bool)


def find_sky_region(image: np.ndarray, *, encoding: str = "display", sun: bool = True,
                    obstructions: bool = True, sun_radius_deg: float = 3.0,
                    corner_ratio: float = 0.12, shrink: float = 0.015) -> SkyRegion:
    """Sky pixels of an image from an unknown camera (module docstring).

    Parameters
    ----------
    image : ndarray (h, w, 3)
        8-bit codes (``encoding="display"``) or linear radiance (``"linear"``).
    sun, obstructions : bool
        Look for the sun / obstructions.
    sun_radius_deg : float
        Radius of the sun disc left out [deg of field; 90 deg = the circle radius].
    corner_ratio : float
        Frame test threshold (step 1).
    shrink : float
        Fraction of the radius the circle is shrunk by to leave the lens rim out (step 2); 0
        keeps every pixel of the image circle (folder mode, where a labelled rim pixel marked
        255 is an error).

    Returns
    -------
    SkyRegion
    """
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] < 3:
        raise BadInputError("image", f"expected an RGB image (h, w, 3), got shape {a.shape}")
    h, w = a.shape[:2]
    if min(h, w) < 8:
        raise BadInputError("image", f"image of {w}x{h} px is too small to hold sky")
    g, s = _grey_small(a)
    notes: list[str] = []
    none = np.zeros((h, w), bool)
    if _is_frame(g, corner_ratio):
        circle = _circle_small(g, s, shrink)
        sky = circle_mask((h, w), circle)
        kind = "fisheye"
        notes.append(f"fisheye frame: circle x={circle[0]:.1f} y={circle[1]:.1f} "
                     f"r={circle[2]:.1f} px")
        obst = find_obstructions(a, circle) & sky if obstructions else none
        if obst.any():
            notes.append(f"obstructions: {obst.sum() / max(sky.sum(), 1):.1%} of the circle")
        sky = sky & ~obst
        px_per_deg = circle[2] / 90.0
    else:
        circle, kind, obst = None, "patch", none
        sky = np.ones((h, w), bool)
        notes.append("sky patch: no dark image surround")
        px_per_deg = max(h, w) / 62.0  # a patch of about 62 deg (SWIMSEG-like crops)
    if encoding == "linear":
        sky &= np.isfinite(a[..., :3]).all(axis=2)
    sun_xy, sun_mask = (None, none)
    if sun:
        sun_xy, sun_mask = find_sun_mask(a, sky, px_per_deg=px_per_deg,
                                         sun_radius_deg=sun_radius_deg, encoding=encoding)
        if sun_xy is not None:
            notes.append(f"sun at x={sun_xy[0]:.1f} y={sun_xy[1]:.1f} px")
    return SkyRegion(kind, sky & ~sun_mask, None if circle is None else circle[:2],
                     None if circle is None else circle[2], sun_xy, sun_mask, obst, notes)


SHADOWBAND_HALF_WIDTH_DEG = 14.0
"""Half-width of a TSI's shadowband strip [deg] (seed section 2.2.2: about 14 % of the sky
below 80 deg zenith)."""


def shadowband_mask(zenith_deg: np.ndarray, azimuth_deg: np.ndarray, sun_azimuth_deg: float,
                    *, half_width_deg: float = SHADOWBAND_HALF_WIDTH_DEG) -> np.ndarray:
    """(h, w) bool: pixels behind a TSI shadowband at the sun's azimuth (needs a calibration).

    The band is the strip within ``half_width_deg`` of the vertical half-plane through the
    sun's azimuth, from the zenith to the horizon on the sun's side (angular distance ``d``
    with ``sin d = sin Z |sin(phi - phi_s)|``); 14 deg hides about 14 % of the sky below 80 deg
    (seed section 2.2.2).
    """
    zen = np.asarray(zenith_deg, dtype=np.float64)
    az = np.asarray(azimuth_deg, dtype=np.float64)
    shape = np.broadcast_shapes(zen.shape, az.shape)
    if zen.shape != shape or az.shape != shape or zen.size < 4096:
        return _band(zen, az, sun_azimuth_deg, half_width_deg)
    # the band's candidates from a float32 pass with a margin far above its rounding, then
    # the float64 rule on them only: the same pixels as the rule on the whole image
    z32, sinz32, az32 = _band_prefilter_arrays(zenith_deg, azimuth_deg)
    hw = np.radians(half_width_deg)
    da32 = np.radians(az32 - np.float32(sun_azimuth_deg))
    m = np.float32(1e-3)
    with np.errstate(invalid="ignore"):
        cand = (sinz32 * np.abs(np.sin(da32)) < np.float32(np.sin(hw)) + m) & (
            (np.cos(da32) > -m) | (z32 < np.float32(hw) + m))
    idx = np.flatnonzero(cand.ravel())
    out = np.zeros(shape, bool)
    out.ravel()[idx] = _band(zen.ravel()[idx], az.ravel()[idx], sun_azimuth_deg,
                             half_width_deg)
    return out


def _band(zen: np.ndarray, az: np.ndarray, sun_azimuth_deg: float, half_width_deg: float
          ) -> np.ndarray:
    """The band rule of :func:`shadowband_mask` on arrays of pixels (float64)."""
    z = np.radians(zen)
    da = np.radians(az - sun_azimuth_deg)
    with np.errstate(invalid="ignore"):
        near = np.sin(z) * np.abs(np.sin(da)) < np.sin(np.radians(half_width_deg))
        side = (np.cos(da) > 0) | (z < np.radians(half_width_deg))
    return np.isfinite(z) & near & side


_BAND_CACHE: dict[tuple[int, int], tuple] = {}


def _band_prefilter_arrays(zen, az) -> tuple:
    """float32 zenith [rad], its sine and azimuth [deg] of a camera's pixels, kept for the last
    few view arrays seen (a TSI's are the same for every image of the camera)."""
    key = (id(zen), id(az))
    hit = _BAND_CACHE.get(key)
    # the entry holds the arrays, so their ids cannot be reused while it is cached
    if hit is not None and hit[0] is zen and hit[1] is az:
        return hit[2]
    z32 = np.radians(np.asarray(zen, dtype=np.float64)).astype(np.float32)
    val = (z32, np.sin(z32), np.asarray(az, dtype=np.float64).astype(np.float32))
    if len(_BAND_CACHE) > 4:
        _BAND_CACHE.clear()
    _BAND_CACHE[key] = (zen, az, val)
    return val
