"""The clear-sky library (CSL) and cloud detection with it (seed sections 4.2.2-4.2.4); the
library itself and the clear periods it is built from are :mod:`skycast.detect.csl_library`
(re-exported here).

**Library** (section 4.2.2, fig. 4.4; 4.2.4, fig. 4.7): the clear-sky red-blue ratio (RBR) by
pixel zenith, scattering and solar zenith angle, accumulated as mergeable sums, and the clear
periods it is built from (:mod:`skycast.detect.csl_library`).

**Detection** (sections 4.2.3-4.2.4, Ghonima et al. 2012): for each image the clear-sky
background RBR_csl is looked up for every pixel at the image's solar zenith (fig. 4.5c);

1. thick cloud where ``RBR - RBR_csl > thick`` (fixed threshold on the difference, fig. 4.3);
2. the haze correction factor (HCF) scales the background to the day's aerosol: the 10th
   percentile of ``RBR / RBR_csl`` over the pixels outside the circumsolar region that are not
   thick, divided by the same percentile in the clear images the library was built from
   (:attr:`ClearSkyLibrary.q10_clear`), bounded to ``hcf_range`` = (1, 1.4): haze only raises
   the clear-sky RBR (section 4.2.4), and a factor below 1 would only follow sensor noise. On a day as clean as the
   library HCF = 1; haze raises it. This is the project's reading of the haze correction of
   Ghonima et al. (2012), which the seed names but does not specify;
3. thin cloud where ``RBR - HCF RBR_csl > thin``, clear otherwise;
4. the sun disc (``sun_mask_deg`` around the sun) is not sky (255). In the circumsolar region
   (within 35 deg) dark thick cloud can fall below the threshold (section 4.2.3): the method
   keeps the seed's behaviour there and the report gives its accuracy separately.

Thresholds are on the RBR difference, so they may depend on the encoding: defaults in
:data:`CSL_THRESHOLDS`, chosen on twin truth of days not used for the acceptance figures.
Pixels of the static obstruction mask stored with the library
(:mod:`skycast.detect.obstruction`) are not sky.

References
----------
Chow, C. W., Urquhart, B., Lave, M., et al. (2011). Intra-hour forecasting with a total sky
imager at the UC San Diego solar energy testbed. Solar Energy 85, 2881-2893.
doi:10.1016/j.solener.2011.08.025
Ghonima, M. S., Urquhart, B., Chow, C. W., et al. (2012). A method for cloud detection and
opacity classification based on ground based sky imagery. Atmos. Meas. Tech. 5, 2881-2892.
doi:10.5194/amt-5-2881-2012
Shields, J. E., Karr, M. E., Johnson, R. W. and Burden, A. R. (2009). Day/night whole sky
imagers for 24-h cloud and sky assessment: history and overview. Appl. Opt. 52, 1605-1616.
Urquhart, B. (2014), sections 4.2.2-4.2.4, figures 4.3-4.7.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skycast.detect import NOT_SKY
from skycast.detect._kernels import HAVE_NUMBA
from skycast.detect.csl_library import (  # the library, re-exported from here
    LIBRARY_FORMAT,
    ClearSkyLibrary,
    clear_images_from_sensors,
    clear_times_from_sensors,
    empty_library,
    is_clear_image,
)
from skycast.detect.features import _EPS
from skycast.geometry.rays import directions

__all__ = [
    "CSL_THRESHOLDS",
    "ClearSkyLibrary",
    "empty_library",
    "CslClassifier",
    "detect_csl",
    "clear_times_from_sensors",
    "clear_images_from_sensors",
    "is_clear_image",
    "LIBRARY_FORMAT",
]

CSL_THRESHOLDS: dict[str, dict[str, float]] = {
    "linear": {"thin": 0.035, "thick": 0.30},
    "display": {"thin": 0.035, "thick": 0.30},
}
"""Thresholds on RBR - RBR_csl per encoding (module docstring). Thick 0.30 was chosen on the
twin's tuning days (``configs/twin/detect-tune-*.yaml``: other cloud fields and dates than the
acceptance days) over a grid (thin 0.02-0.08, thick 0.2-0.55) by the mean of three-class and
binary accuracy; the former 0.20 called most truth-thin cloud thick. Thin 0.02 scored 0.005-0.014
higher there but is below the library's own clear-sky residual (6 % of a clear image's pixels
came out thin), so thin stays 0.035."""


class CslClassifier:
    """CSL detection for one camera with its per-pixel geometry precomputed.

    Parameters
    ----------
    library : ClearSkyLibrary
    zenith_deg, azimuth_deg : ndarray (h, w)
        View directions of the pixels [deg] (``CameraModel.view_directions``), NaN outside.
    sky : ndarray (h, w) bool, optional
        Static sky mask (obstructions removed); default all pixels with a direction < 90 deg.
    thin, thick : float, optional
        Thresholds on RBR - RBR_csl (default :data:`CSL_THRESHOLDS` of the encoding).
    circumsolar_deg : float
        Pixels nearer the sun are left out of the haze correction estimate.
    sun_mask_deg : float
        Pixels nearer the sun are not sky (255) [deg].
    hcf_range : (float, float)
        Bounds of the haze correction factor.
    use_numba : bool
        Use the compiled kernels (default where numba is installed).
    """

    def __init__(self, library: ClearSkyLibrary, zenith_deg: np.ndarray,
                 azimuth_deg: np.ndarray, sky: np.ndarray | None = None, *,
                 thin: float | None = None, thick: float | None = None,
                 circumsolar_deg: float = 35.0, sun_mask_deg: float = 2.5,
                 hcf_range: tuple[float, float] = (1.0, 1.4), use_numba: bool | None = None):
        zen = np.asarray(zenith_deg, dtype=np.float64)
        self.shape = zen.shape
        ok = np.isfinite(zen) & (zen < 90.0) & np.isfinite(azimuth_deg)
        if sky is not None:
            ok &= np.asarray(sky, bool)
        self.library = library
        self.index = np.flatnonzero(ok.ravel())
        self.zbin = library._zbin(zen.ravel()[self.index]).astype(np.int64)
        v = directions(zen.ravel()[self.index], np.asarray(azimuth_deg).ravel()[self.index])
        self.vec = np.ascontiguousarray(v, dtype=np.float32)
        th = CSL_THRESHOLDS[library.encoding]
        self.thin = th["thin"] if thin is None else float(thin)
        self.thick = th["thick"] if thick is None else float(thick)
        self.circumsolar_deg = circumsolar_deg
        self.sun_mask_deg = sun_mask_deg
        self.hcf_range = hcf_range
        self.use_numba = HAVE_NUMBA if use_numba is None else (use_numba and HAVE_NUMBA)
        n = self.index.size
        self._rbr = np.empty(n, np.float32)
        self._csl = np.empty(n, np.float32)
        self._cos = np.empty(n, np.float32)  # cosine of the scattering angle
        self.last: dict[str, float] = {}
        self._edges: tuple | None = None

    def __call__(self, image: np.ndarray, sun_zenith_deg: float, sun_azimuth_deg: float, *,
                 haze_correction: bool = True, sky: np.ndarray | None = None) -> np.ndarray:
        """Classes (h, w) uint8 of one image (module docstring, steps 1-4).

        ``sky`` (h, w) bool, optional: this image's own sky pixels within the classifier's
        (its missing pixels, a TSI's shadowband strip at this image's sun azimuth). The
        result equals that of a classifier built with this mask (the haze factor is taken
        over the same pixels, in the same order), without building one per image."""
        img = np.asarray(image)
        if img.shape[:2] != self.shape:
            raise ValueError(f"image {img.shape[:2]} does not match the camera {self.shape}")
        flat = np.ascontiguousarray(img.reshape(-1, img.shape[2]))
        sun = directions(sun_zenith_deg, sun_azimuth_deg).astype(np.float32)
        table = self.library.table(sun_zenith_deg)
        eps = np.float32(_EPS[self.library.encoding])
        step = np.float32(self.library.scattering_step_deg)
        if self.use_numba:
            from skycast.detect._kernels import csl_pass1

            cos_edges, lut = self._bin_edges(float(step), table.shape[1])
            csl_pass1(flat, self.index, eps, self.zbin, self.vec, sun, cos_edges, lut, table,
                      self._rbr, self._csl, self._cos)
        else:
            red = flat[self.index, 0].astype(np.float32)
            blue = flat[self.index, 2].astype(np.float32)
            self._rbr[:] = (red + eps) / (blue + eps)
            self._cos[:] = np.clip(self.vec @ sun, -1.0, 1.0)
            chi = np.degrees(np.arccos(self._cos))
            cb = np.minimum((chi / step).astype(np.int64), table.shape[1] - 1)
            self._csl[:] = table[self.zbin, cb]
        keep = None
        if sky is not None:
            keep = np.asarray(sky, bool).ravel()[self.index]
            if keep.all():
                keep = None
        hcf = 1.0
        if haze_correction:
            hcf = self.haze_factor(keep)
        out = np.full(self.shape[0] * self.shape[1], NOT_SKY, np.uint8)
        if self.use_numba:
            from skycast.detect._kernels import csl_pass2

            csl_pass2(self._rbr, self._csl, self._cos, np.float32(hcf), np.float32(self.thin),
                      np.float32(self.thick), np.float32(np.cos(np.radians(self.sun_mask_deg))),
                      self.index, out)
        else:
            r, c = self._rbr, self._csl
            cls = np.zeros(r.size, np.uint8)
            cls[r - hcf * c > self.thin] = 1
            cls[r - c > self.thick] = 2
            cls[~np.isfinite(r) | (self._cos > np.float32(np.cos(np.radians(self.sun_mask_deg))))] \
                = NOT_SKY
            out[self.index] = cls
        if keep is not None:
            out[self.index[~keep]] = NOT_SKY
        self.last = {"haze_correction_factor": float(hcf)}
        return out.reshape(self.shape)

    def _bin_edges(self, step_deg: float, n_bins: int) -> tuple[np.ndarray, np.ndarray]:
        """Cosines of the scattering bins' lower edges (decreasing) and a guess table of the
        bin over 4,096 cells of the cosine (the kernel's bin search starts there)."""
        if self._edges is None or self._edges[0] != (step_deg, n_bins):
            edges = np.cos(np.radians(np.arange(n_bins + 1) * step_deg)).astype(np.float32)
            edges[0] = np.float32(2.0)  # every cosine is in bin 0 or above
            m = 4096
            d = (np.arange(m + 1) / m * 2.0 - 1.0).astype(np.float32)
            chi = np.degrees(np.arccos(np.clip(d, -1.0, 1.0)))
            lut = np.minimum((chi / step_deg).astype(np.int64), n_bins - 1).astype(np.int64)
            self._edges = ((step_deg, n_bins), edges, lut)
        return self._edges[1], self._edges[2]

    def haze_factor(self, keep: np.ndarray | None = None) -> float:
        """The haze correction factor of the image last passed (module docstring, step 2);
        ``keep``: the classifier's pixels that are sky in that image (default all)."""
        rbr, csl, cos = (self._rbr, self._csl, self._cos) if keep is None else (
            self._rbr[keep], self._csl[keep], self._cos[keep])
        step = max(1, rbr.size // 100_000)
        r, c, cs = rbr[::step], csl[::step], cos[::step]
        ok = np.isfinite(r) & (cs < np.cos(np.radians(self.circumsolar_deg))) & \
            (r - c <= self.thick)
        if ok.sum() < 100:
            return 1.0
        q10 = float(np.percentile(r[ok] / c[ok], 10))
        return float(np.clip(q10 / self.library.q10_clear, *self.hcf_range))


_CLASSIFIERS: dict[tuple, tuple[Any, Any, CslClassifier]] = {}


def _library_fingerprint(library: ClearSkyLibrary) -> tuple:
    """What a :class:`CslClassifier` reads of a library (its statistics, bins, encoding and
    clear-image percentile): libraries with equal fingerprints classify alike."""
    import hashlib

    h = hashlib.sha1()
    for a in (library.count, library.rbr_sum):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    return (library.encoding, library.shape, library.zenith_step_deg,
            library.scattering_step_deg, library.sun_zenith_step_deg, float(library.q_sum),
            int(library.q_n), h.hexdigest())


def detect_csl(image: np.ndarray, library: ClearSkyLibrary, geometry: Any, *,
               sky: np.ndarray | None = None, encoding: str | None = None,
               haze_correction: bool = True, **options: Any) -> np.ndarray:
    """Classes (h, w) uint8 of one image with the clear-sky library (module docstring).

    ``geometry`` is a :class:`skycast.detect.interface.SolarGeometry`. The per-camera
    precomputation (:class:`CslClassifier`, over every pixel with a view direction) is cached
    for the last few geometry arrays and library contents seen (a library read again from
    storage for each block of images reuses it while its statistics are unchanged); ``sky``
    (which may change from image to image: its missing pixels, a TSI's shadowband) selects
    this image's pixels at the call.
    """
    if encoding is not None and encoding != library.encoding:
        raise ValueError(f"image encoding {encoding!r} differs from the library's "
                         f"{library.encoding!r} (build one library per encoding)")
    fp = _library_fingerprint(library)
    key = (id(geometry.zenith_deg), id(geometry.azimuth_deg), fp,
           tuple(sorted(options.items())))
    hit = _CLASSIFIERS.get(key)
    # the entry holds the arrays it was built for, so their ids cannot be reused by new
    # arrays while it is cached; a hit is the same zenith and azimuth objects and a library
    # whose statistics are those of the one the classifier holds (checked again: that one may
    # have been changed in place since)
    if (hit is not None and hit[0] is geometry.zenith_deg and hit[1] is geometry.azimuth_deg
            and (hit[2].library is library or _library_fingerprint(hit[2].library) == fp)):
        clf = hit[2]
    else:
        if len(_CLASSIFIERS) > 4:
            _CLASSIFIERS.clear()
        clf = CslClassifier(library, geometry.zenith_deg, geometry.azimuth_deg, None, **options)
        _CLASSIFIERS[key] = (geometry.zenith_deg, geometry.azimuth_deg, clf)
    return clf(image, geometry.sun_zenith_deg, geometry.sun_azimuth_deg,
               haze_correction=haze_correction, sky=sky)
