"""Stray light from shaded and unshaded image pairs (seed section 2.5.7, fig. 2.12).

The seed blocked the direct beam with a hand-held shade on a clear day and compared images taken
30 s apart: "the residual fractional intensity (I2 - I1) / I1 ... where I1 is the image with the
shade ... and I2 is the image without the shade", and the shift ``RBR2 - RBR1`` of the
red-blue ratio. It found "an overall increase in measured intensity averaging 12 % across the
image", rings, forward scattering, and "spots along the intersection of the solar principal
plane and the image plane" (the plane through the camera's zenith and the sun).

:func:`stray_light` computes both maps on linear HDR RGB images, leaves out the shade itself
(pixels the shade darkens below ``shade_ratio`` of the unshaded image, grown by a margin) and
the pixels outside the field of view, and reports their means and where the stray light sits
relative to the principal plane: the mean inside a band along the line through the image
centre and the sun against the mean outside it, the profile along that line (in units of the
sun's offset from the centre; negative is opposite the sun), and the profile's peaks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_rgb

__all__ = ["StrayLightResult", "stray_light", "find_sun"]


@dataclass
class StrayLightResult:
    """Maps and figures of :func:`stray_light`.

    Attributes
    ----------
    fraction : (H, W) float32 (I2 - I1) / I1 of the luminance, NaN where not analysed
    rbr_shift : (H, W) float32 RBR2 - RBR1, NaN where not analysed
    mask : (H, W) bool analysed pixels; ``shade`` the shade's footprint found
    sun_xy_px, center_xy_px : (x, y) [px] (sun None when not found)
    mean_fraction, median_fraction : of the fraction over the analysed pixels
    mean_rbr_shift : mean RBR shift without the 1 % extremes at each end
    plane : principal-plane figures (band and off-band means, ratio, profile, peaks)
    """

    fraction: np.ndarray
    rbr_shift: np.ndarray
    mask: np.ndarray
    shade: np.ndarray
    sun_xy_px: tuple[float, float] | None
    center_xy_px: tuple[float, float]
    mean_fraction: float
    median_fraction: float
    mean_rbr_shift: float
    plane: dict = field(default_factory=dict)

    def summary(self) -> dict:
        out = {"stray_light_mean_fraction": self.mean_fraction,
               "stray_light_median_fraction": self.median_fraction,
               "stray_light_rbr_shift_mean": self.mean_rbr_shift,
               "stray_light_pixels": int(self.mask.sum()),
               "sun_xy_px": list(self.sun_xy_px) if self.sun_xy_px else None,
               "center_xy_px": list(self.center_xy_px)}
        for k in ("band_mean_fraction", "off_band_mean_fraction", "band_ratio", "peaks_u"):
            if k in self.plane:
                out[f"principal_plane_{k}"] = self.plane[k]
        return out


def find_sun(rgb: np.ndarray, *, top_fraction: float = 1e-4) -> tuple[float, float] | None:
    """(x, y) centroid of the brightest pixels of a linear image (the saturated sun: those
    within 10 % of the maximum, at least the ``top_fraction`` brightest), or None when the
    brightest value is not well above the sky (no sun in view)."""
    lum = np.nan_to_num(np.asarray(rgb, np.float64).mean(axis=-1))
    flat = lum.ravel()
    pos = flat[flat > 0]
    top = float(flat.max()) if flat.size else 0.0
    if pos.size == 0 or top < 5.0 * np.median(pos):
        return None
    k = max(1, int(top_fraction * flat.size))
    thr = min(0.9 * top, float(np.partition(flat, -k)[-k]))
    y, x = np.nonzero(lum >= thr)
    return float(np.mean(x)), float(np.mean(y))


def _trimmed_mean(v: np.ndarray, cut: float = 0.01) -> float:
    """Mean without the lowest and highest ``cut`` share (RBR explodes where blue is ~0)."""
    if v.size == 0:
        return float("nan")
    lo, hi = np.quantile(v, [cut, 1 - cut])
    return float(np.mean(v[(v >= lo) & (v <= hi)]))


def _shade_footprint(cand: np.ndarray, sun) -> np.ndarray:
    """The connected region of ``cand`` holding (or nearest to) the sun; else the largest."""
    import cv2

    if not cand.any():
        return cand
    n, lab = cv2.connectedComponents(cand.astype(np.uint8), connectivity=8)
    if n <= 2:
        return cand
    if sun is not None:
        yy, xx = np.nonzero(cand)
        d = (xx - sun[0]) ** 2 + (yy - sun[1]) ** 2
        keep = lab[yy[np.argmin(d)], xx[np.argmin(d)]]
    else:
        keep = 1 + int(np.argmax(np.bincount(lab[cand])[1:]))
    return lab == keep


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    if r <= 0:
        return mask
    import cv2

    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


def stray_light(shaded, unshaded, *, valid=None, sun_xy_px=None, center_xy_px=None,
                shade_ratio: float = 0.35, margin_px: int | None = None,
                dim_fraction: float = 0.02,
                band_fraction: float = 0.05, profile_step: float = 0.05) -> StrayLightResult:
    """Residual fractional intensity and RBR shift of a shaded/unshaded pair (fig. 2.12).

    Parameters
    ----------
    shaded, unshaded : (H, W, 3) linear RGB (HDR composites, dark- and flat-corrected) of the
        same clear sky with the direct beam blocked (I1) and not (I2)
    valid : (H, W) bool field of view (default: pixels with positive signal in both)
    sun_xy_px : (x, y) of the sun [px] (default: :func:`find_sun` on the unshaded image)
    center_xy_px : (x, y) of the image centre / principal point [px] (default: the image centre)
    shade_ratio : the shade's footprint is the connected region where ``I1 < shade_ratio I2``
        that holds the sun (or, without a sun, the largest such region; bright ghosts darken
        no shaded pixel, so they are not taken for the shade)
    dim_fraction : without ``valid``, pixels dimmer than this fraction of the median are left
        out (the fringe of the image circle)
    margin_px : the footprint grows by this margin [px] (default 1 % of the image + 2)
    band_fraction : half width of the principal-plane band [fraction of min(H, W) / 2]
    profile_step : bin width of the profile along the plane [sun offsets]

    Raises
    ------
    BadInputError
        Images of different shapes or without common valid pixels.

    References
    ----------
    Urquhart (2014), section 2.5.7, fig. 2.12.
    """
    i1 = check_rgb(shaded, source="stray light", name="shaded image").astype(np.float64)
    i2 = check_rgb(unshaded, source="stray light", name="unshaded image").astype(np.float64)
    if i1.shape != i2.shape:
        raise BadInputError("stray light", f"shaded image {i1.shape[:2]} and unshaded image "
                            f"{i2.shape[:2]} differ in size")
    h, w, _ = i1.shape
    l1, l2 = i1.mean(axis=-1), i2.mean(axis=-1)
    ok = np.isfinite(l1) & np.isfinite(l2) & (l1 > 0) & (l2 > 0)
    if valid is not None:
        ok &= np.asarray(valid, bool)
    else:  # leave out the dim fringe of the image circle (noise, no blue to divide by)
        med = np.median(l1[ok]) if ok.any() else 0.0
        ok &= (l1 > dim_fraction * med) & (l2 > dim_fraction * med)
    sun = tuple(sun_xy_px) if sun_xy_px is not None else find_sun(i2)
    shade = _shade_footprint(ok & (l1 < shade_ratio * l2), sun)
    m = int(margin_px) if margin_px is not None else int(0.01 * max(h, w)) + 2
    mask = ok & ~_dilate(shade, m)
    if mask.sum() < 10:
        raise BadInputError("stray light", "no sky pixels left outside the shade")
    frac = np.full((h, w), np.nan, np.float32)
    frac[mask] = ((l2 - l1) / l1)[mask]
    from skycast.detect.frame import red_blue_ratio

    rbr1 = red_blue_ratio(i1, encoding="linear")
    rbr2 = red_blue_ratio(i2, encoding="linear")
    drbr = np.full((h, w), np.nan, np.float32)
    good = mask & np.isfinite(rbr1) & np.isfinite(rbr2)
    drbr[good] = (rbr2 - rbr1)[good]
    cx, cy = center_xy_px if center_xy_px is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
    plane: dict = {}
    if sun is not None and np.hypot(sun[0] - cx, sun[1] - cy) > 1.0:
        dx, dy = sun[0] - cx, sun[1] - cy
        d2 = dx * dx + dy * dy
        yy, xx = np.mgrid[0:h, 0:w]
        u = ((xx - cx) * dx + (yy - cy) * dy) / d2
        v = np.abs((xx - cx) * dy - (yy - cy) * dx) / np.sqrt(d2)
        band = v <= band_fraction * min(h, w) / 2.0
        fb = frac[mask & band]
        fo = frac[mask & ~band]
        plane["band_mean_fraction"] = float(np.mean(fb)) if fb.size else None
        plane["off_band_mean_fraction"] = float(np.mean(fo)) if fo.size else None
        if fb.size and fo.size and np.mean(fo) != 0:
            plane["band_ratio"] = float(np.mean(fb) / np.mean(fo))
        edges = np.arange(-3.0, 3.0 + profile_step, profile_step)
        sel = mask & band
        k = np.searchsorted(edges, u[sel]) - 1
        inb = (k >= 0) & (k < len(edges) - 1)
        cnt = np.bincount(k[inb], minlength=len(edges) - 1)
        sm = np.bincount(k[inb], weights=frac[sel][inb], minlength=len(edges) - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            prof = np.where(cnt >= 3, sm / np.maximum(cnt, 1), np.nan)
        centres = 0.5 * (edges[:-1] + edges[1:])
        plane["profile_u"] = centres[np.isfinite(prof)].tolist()
        plane["profile_fraction"] = prof[np.isfinite(prof)].tolist()
        plane["peaks_u"] = _peaks(centres, prof)
    return StrayLightResult(frac, drbr, mask, shade, sun, (float(cx), float(cy)),
                            float(np.mean(frac[mask])), float(np.median(frac[mask])),
                            _trimmed_mean(drbr[good]), plane)


def _peaks(u: np.ndarray, prof: np.ndarray) -> list[float]:
    """Positions of the profile's local maxima standing out from their surroundings."""
    from scipy.signal import find_peaks

    ok = np.isfinite(prof)
    if ok.sum() < 5:
        return []
    p = np.interp(np.arange(prof.size), np.flatnonzero(ok), prof[ok])
    base = np.median(p)
    prom = max(0.25 * (np.max(p) - base), 1e-3)
    idx, _ = find_peaks(p, prominence=prom)
    return [float(u[i]) for i in idx if ok[i]]
