"""Static obstruction mask of one camera, found from many of its images (beyond the seed).

Buildings, masts, trees and walls in a sky camera's field of view do not change with the sky:
over a day their colour stays what the material and the daylight make it, while every sky
pixel changes as clouds pass and the sun moves (clear-sky R / B itself changes with the
scattering angle, seed section 4.2.2, fig. 4.4). A bright static wall is as white as cloud in
one image (the limit of :func:`skycast.detect.sky_region.find_obstructions`, which finds only
dark regions), but not over many.

:class:`ObstructionAccumulator` keeps per-pixel sums over the images of one camera (count,
sum and sum of squares of R / B, count of images in which the pixel is dark, i.e. below
``dark_ratio`` of the median sky brightness of that image), so that days can be added one
image at a time and nothing but (h, w) arrays is held. :meth:`ObstructionAccumulator.mask`
then marks a pixel obstructed where

1. it is dark in at least ``dark_frac`` of the images (a dark building), or
2. its R / B varies over time by less than ``static_frac`` of the sky's typical variation
   (the median over the field of view of the per-pixel temporal standard deviation of R / B)
   -- a static surface, bright or dark;

keeps the connected regions of at least ``min_px`` pixels that touch the rim of the field of
view (objects stand on the horizon; a static patch of sky in the middle of the image is not an
obstruction), and closes small holes. Rule 2 needs a sky that varies: with fewer than
``min_images`` images, or a sky whose typical R / B variation is below ``min_sky_std`` = 0.08,
only rule 1 applies and the result says so (:attr:`ObstructionMask.notes`): on a cloudless day
the clear sky away from the sun keeps its R / B too (twin clear days: median temporal standard
deviation 0.017 on the USI-like HDR camera, 0.055 on the TSI-like JPEG camera, where rule 2
would mark 9 % of the sky), while broken cloud moves it by 0.12-0.16 (twin partly cloudy and
thin-cirrus days), so the mask is found from days with clouds passing.

The rule and its defaults are the project's (no published method is followed); they are
checked on a twin camera with a planted bright wall and a dark building
(tests/skycast/detect/test_obstruction.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ObstructionAccumulator", "ObstructionMask"]


@dataclass
class ObstructionMask:
    """A static obstruction mask and how it was found.

    Attributes
    ----------
    obstructed : ndarray (h, w) bool
    n_images : int
    sky_rbr_std : float
        Median temporal standard deviation of R / B over the field of view [1].
    rules : tuple of str
        The rules applied (``"dark"``, ``"static"``).
    notes : list of str
    """

    obstructed: np.ndarray
    n_images: int
    sky_rbr_std: float
    rules: tuple[str, ...]
    notes: list[str] = field(default_factory=list)


class ObstructionAccumulator:
    """Per-pixel statistics of many images of one camera (module docstring).

    Parameters
    ----------
    shape : (h, w)
    field_of_view : ndarray (h, w) bool, optional
        Pixels that see in front of the lens (the sky circle above the horizon); default all.
    encoding : {"display", "linear"}
        Offset of the ratio against noise in dark pixels (1 code for 8-bit values).
    dark_ratio : float
        A pixel is dark in an image below this fraction of the image's median brightness over
        the field of view [1].
    """

    def __init__(self, shape: tuple[int, int], field_of_view: np.ndarray | None = None, *,
                 encoding: str = "display", dark_ratio: float = 0.3,
                 use_numba: bool | None = None):
        from skycast.detect._kernels import HAVE_NUMBA

        self.use_numba = HAVE_NUMBA if use_numba is None else (use_numba and HAVE_NUMBA)
        self.shape = tuple(int(s) for s in shape)
        self.fov = (np.ones(self.shape, bool) if field_of_view is None
                    else np.asarray(field_of_view, bool).copy())
        if self.fov.shape != self.shape:
            raise ValueError(f"field of view {self.fov.shape} does not match {self.shape}")
        self.eps = 1.0 if encoding == "display" else 1e-3
        self.dark_ratio = float(dark_ratio)
        self.n = np.zeros(self.shape, np.int32)
        self.s1 = np.zeros(self.shape, np.float64)
        self.s2 = np.zeros(self.shape, np.float64)
        self.n_dark = np.zeros(self.shape, np.int32)
        self.n_images = 0

    def add(self, image: np.ndarray, valid: np.ndarray | None = None) -> None:
        """Add one (h, w, 3) image; ``valid`` (h, w) bool leaves out pixels of this image only
        (the sun disc, a shadowband, saturated glare, missing values)."""
        img = np.asarray(image, dtype=np.float32)
        if img.shape[:2] != self.shape or img.ndim != 3:
            raise ValueError(f"image {img.shape} does not match the camera {self.shape}")
        if self.use_numba and img.shape[2] >= 3:
            self._add_numba(img, valid)
            return
        ok = self.fov.copy()
        for b in range(img.shape[2]):  # band by band (no strided reduction)
            ok &= np.isfinite(img[..., b])
        if valid is not None:
            ok &= np.asarray(valid, bool)
        if not ok.any():
            return
        q = (img[..., 0] + self.eps) / (img[..., 2] + self.eps)
        # the band mean in float32 (the sums of ``img.mean(axis=-1)``, band by band)
        bright = img[..., 0].copy()
        for b in range(1, img.shape[2]):
            bright += img[..., b]
        bright /= np.float32(img.shape[2])
        med = float(np.median(bright[ok]))
        self.n += ok
        # the sums over this image's pixels only (adding 0 elsewhere changes nothing)
        np.add(self.s1, q, out=self.s1, where=ok)
        q2 = q.astype(np.float64)
        np.multiply(q2, q2, out=q2)
        np.add(self.s2, q2, out=self.s2, where=ok)
        self.n_dark += ok & (bright < self.dark_ratio * med)
        self.n_images += 1

    def _add_numba(self, img: np.ndarray, valid: np.ndarray | None) -> None:
        """:meth:`add` with the sums in one compiled pass (:func:`skycast.detect._kernels.
        obstruction_sums`): the same float32 ratio and band mean and the same float64 sums,
        so the same statistics bit for bit (tests/skycast/detect/test_obstruction.py)."""
        from skycast.detect._kernels import obstruction_sums

        nb = img.shape[2]
        flat = np.ascontiguousarray(img).reshape(-1, nb)
        fov = self.fov.ravel()
        val = fov if valid is None else np.ascontiguousarray(np.asarray(valid, bool)).ravel()
        if val.size != fov.size:
            raise ValueError(f"valid mask {np.shape(valid)} does not match {self.shape}")
        bright = np.empty(fov.size, np.float32)
        ok, used = obstruction_sums(flat, fov, val, np.float32(self.eps), self.n.ravel(),
                                    self.s1.ravel(), self.s2.ravel(), bright)
        if used == 0:
            return
        med = float(np.median(bright[ok]))
        self.n_dark += (ok & (bright < self.dark_ratio * med)).reshape(self.shape)
        self.n_images += 1

    def rbr_std(self) -> np.ndarray:
        """(h, w) temporal standard deviation of R / B [1], NaN with fewer than 2 images."""
        with np.errstate(invalid="ignore", divide="ignore"):
            m = self.s1 / self.n
            v = self.s2 / self.n - m**2
        return np.where(self.n >= 2, np.sqrt(np.maximum(v, 0.0)), np.nan)

    def mask(self, *, dark_frac: float = 0.9, static_frac: float = 0.15,
             min_images: int = 20, min_sky_std: float = 0.08, min_px: int | None = None,
             rim_frac: float = 0.03) -> ObstructionMask:
        """The obstruction mask (module docstring, rules 1-2 and the clean-up).

        Parameters
        ----------
        dark_frac : float
            Rule 1: share of a pixel's images in which it is dark [1].
        static_frac : float
            Rule 2: a pixel's temporal R / B standard deviation below this share of the sky's
            median one [1].
        min_images, min_sky_std : int, float
            Rule 2 applies only with this many images and a sky whose median temporal R / B
            standard deviation reaches ``min_sky_std`` [1].
        min_px : int, optional
            Smallest region kept [px] (default 0.05 % of the field of view, at least 4).
        rim_frac : float
            A region must reach within this share of the field of view's radius of its rim.
        """
        import cv2

        notes: list[str] = []
        seen = self.fov & (self.n > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            dark = seen & (self.n_dark >= dark_frac * self.n)
        std = self.rbr_std()
        sky_std = float(np.nanmedian(std[seen])) if seen.any() else float("nan")
        rules = ["dark"]
        cand = dark.copy()
        if self.n_images < min_images:
            notes.append(f"{self.n_images} images (< {min_images}): only dark obstructions")
        elif not np.isfinite(sky_std) or sky_std < min_sky_std:
            notes.append(f"the sky hardly varied (median R/B std {sky_std:.3f} < "
                         f"{min_sky_std}): only dark obstructions")
        else:
            rules.append("static")
            cand |= seen & (std < static_frac * sky_std)
        # regions touching the rim of the field of view
        fov8 = self.fov.astype(np.uint8)
        dist = cv2.distanceTransform(np.pad(fov8, 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
        radius = float(dist.max()) if dist.size else 0.0
        rim = self.fov & (dist <= max(1.5, rim_frac * radius))
        k = 3
        se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        c8 = cv2.morphologyEx(cand.astype(np.uint8), cv2.MORPH_OPEN, se)
        n_lab, lab, stats, _ = cv2.connectedComponentsWithStats(c8, connectivity=8)
        floor = max(4, int(0.0005 * self.fov.sum())) if min_px is None else int(min_px)
        touch = np.unique(lab[rim & (lab > 0)])
        keep = [i for i in touch if stats[i, cv2.CC_STAT_AREA] >= floor]
        out = np.isin(lab, keep) & (lab > 0)
        out = cv2.morphologyEx(out.astype(np.uint8), cv2.MORPH_CLOSE, se).astype(bool)
        out &= self.fov
        notes.append(f"{len(keep)} regions, {out.sum() / max(int(self.fov.sum()), 1):.1%} of "
                     "the field of view")
        return ObstructionMask(out, self.n_images, sky_std, tuple(rules), notes)
