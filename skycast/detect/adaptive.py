"""Cloud detection that adapts to each camera and each image (no calibration, no clock).

A fixed red/blue threshold is right for one camera's colour response and wrong for the next
(``rbr``'s 0.6 scores 0.72 on one held-out camera where a threshold tuned on that camera
scores 0.93); a threshold chosen anew on every image (``hyta``) follows every histogram, also
the unimodal ones where the split falls inside the clear sky. ``adaptive`` does both in turn:

1. **the camera's threshold** (:func:`camera_reference`), anchored on the camera's clear sky:
   the minimum-cross-entropy threshold (Li and Lee 1993) of the normalised ratio
   ``(B - R) / (B + R)`` pooled over the sky pixels of every image of the camera (a folder's
   images of one size) splits the pooled pixels into cloud and sky (the pooled histogram of
   many skies is bimodal even where single images are not); the median ratio of the sky side
   is the camera's clear level ``c``, and the camera's threshold is ``min(default,
   clear_fraction * c)``, at least ``default - max_camera_shift``. Grey cloud has a ratio
   near 0 on every camera while the clear sky's ratio scales with the camera's colour
   saturation, so a desaturated camera (clear sky at 0.08-0.10, the WAHRSIS frames) gets a
   threshold at the same fraction of its clear level as the default is of a saturated
   camera's (0.18 of 0.30: ``clear_fraction`` 0.6), and a camera whose clear sky is at least
   as blue keeps the fixed default (the pooled split itself moves with the folder's mix of
   clear and cloudy images: 0.21 on SWIMSEG's patches, 0.15 on SWIMCAT's, one camera).
   ``clear_fraction`` 0 uses the bounded pooled threshold itself (the former rule). With
   fewer than ``min_images`` images the fixed ``default`` stands.
2. **the image's threshold** (:func:`image_threshold`): Otsu's threshold of the image's own
   ratio histogram where the histogram is bimodal (Otsu's separability
   ``eta = sigma_between^2 / sigma^2`` at least ``min_separability``, optionally a valley at
   the threshold, :func:`histogram_dip` at most ``max_dip``, at least ``min_class_fraction``
   of the pixels on each side and the two sides' means at least ``min_mode_gap`` apart: sky
   and cloud, not two shades of one cloud), bounded to the camera's
   threshold ``+- max_image_shift``; a unimodal image (all clear, all overcast, or a smooth
   clear-sky gradient) keeps the camera's threshold. This is the hybrid thresholding idea of
   Li et al. (2011) with Otsu's separability as the bimodality test in place of a spread limit
   (the spread of a clear whole sky, horizon to zenith, is above Li et al.'s 0.03 on every
   real frame we have, so their test calls every image bimodal).
3. **thin and thick**: a cloud pixel is thick where its ratio lies more than ``thick_depth``
   times the span ``c - T`` below the threshold ``T``, with ``c`` the median ratio of the
   image's clear pixels (the camera's clear level, :attr:`CameraReference.clear_level`, where
   fewer than ``min_clear_fraction`` of the pixels are clear): thin cloud is the bluish veil
   just below the threshold, thick the grey and white cloud far below it. Scaling by the span
   keeps the rule for cameras whose colours are compressed (a desaturated camera brings clear
   sky and cloud ratios closer together). With ``dark_ratio`` > 0 a cloud pixel darker than
   ``dark_ratio`` times the clear sky's brightness (mean of R, G, B; the median of the
   image's clear pixels, else the camera's, :attr:`CameraReference.clear_brightness`) is
   thick too: thin cloud adds scattered light to the sky behind it, only optically thick
   cloud (the diffuse-transmission regime, optical depth above a few) can be darker than the
   clear sky (a grey cumulus base whose ratio a desaturated camera leaves near the clear
   sky's). ``dark_ratio`` 1.15 (thick unless clearly brighter than the clear sky: SWIMCAT's
   veil patches are 1.38-1.78 times as bright as its clear sky, its thick-dark ones
   0.35-1.07 times, p10-p90) was chosen on SWIMCAT's categories and the twin (docs/DETECT.md).
4. **the sun**: pixels of ``sun_mask`` (the sun disc and its saturated glare found by
   :func:`skycast.detect.sky_region.find_sun_mask`) are classified ``sun_class`` (default clear:
   a sun the detector sees as a disc is not behind thick cloud, and its glare hides what is
   there), never 255: a labelled sky pixel marked 255 is an error.

Ratios are independent of exposure (a white-balance error of the camera shifts the ratio of
every pixel alike, which step 1 absorbs); 8-bit pixels with a clipped channel read as white
(ratio 0: cloud), which is what they are away from the sun.

References
----------
Li, Q., Lu, W. and Yang, J. (2011). A hybrid thresholding algorithm for cloud detection on
ground-based color images. J. Atmos. Oceanic Technol. 28, 1286-1296.
doi:10.1175/JTECH-D-11-00009.1
Li, C. H. and Lee, C. K. (1993). Minimum cross entropy thresholding. Pattern Recognition 26,
617-625. doi:10.1016/0031-3203(93)90115-D
Otsu, N. (1979). A threshold selection method from gray-level histograms. IEEE Trans. Syst.
Man Cybern. 9, 62-66. doi:10.1109/TSMC.1979.4310076
Dev, S., Lee, Y. H. and Winkler, S. (2017). Color-based segmentation of sky/cloud images from
ground-based cameras. IEEE JSTARS 10, 231-242. doi:10.1109/JSTARS.2016.2558474
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from skycast.detect import CLEAR, NOT_SKY, THICK, THIN
from skycast.detect.features import Encoding, nrbr
from skycast.detect.thresholds import min_cross_entropy_threshold

__all__ = ["ADAPTIVE_DEFAULTS", "IMAGE_RULE", "CameraReference", "otsu_threshold", "image_threshold",
           "reference_sample", "camera_reference", "detect_adaptive", "classify_ratio",
           "histogram_dip", "thick_threshold", "dark_threshold", "split_stats", "is_bimodal"]

ADAPTIVE_DEFAULTS = {
    "default": 0.18,            # fixed cloud threshold on (B - R) / (B + R) without a camera
    "max_camera_shift": 0.20,   # the camera's threshold within default +- this (0: default)
    "clear_fraction": 0.6,      # camera threshold min(default, this x its clear level) [2]
    "min_images": 3,            # images needed for a camera threshold
    "min_separability": 0.70,   # Otsu's eta for an image to count as bimodal
    "max_dip": 1.0,             # and its histogram's valley below this fraction of the peaks
    "min_class_fraction": 0.05,  # and each side of its split at least this share of the pixels
    "min_mode_gap": 0.20,       # and the two sides' means at least this far apart [1]
    "max_image_shift": 1.0,     # the image's threshold within the camera's +- this
    "thick_depth": 1.0,         # thick this many clear-to-threshold spans below the threshold
    "dark_ratio": 1.15,         # or darker than this multiple of the clear sky (0: off)
    "min_clear_fraction": 0.05,  # clear pixels an image needs to set its own span
}
"""Tuning of :func:`detect_adaptive`: the choice of ``python docs/detect_transfer.py`` on all
three sources (twin, SWIMSEG, SWIMCAT; each scored as the mean of its whole images and of
3 x 3 tiles cut from them, so that the choice also holds for small views of one class; the
thin / thick pair on the twin and SWIMCAT, the sources that label thickness); each source's
held-out choice and score are in docs/DETECT.md ("Across cameras"). ``max_dip`` 1: the valley test did not help on any
source. ``max_camera_shift`` is 0.20, not the grid's 0: the labelled sources share one
colour rendering (clear sky near 0.3) and the twin source mixes 40 camera responses in one
"folder", so none of them rewards the folder's pooled threshold, while the real WAHRSIS
frames (clear sky at 0.05-0.14) are 96 % cloud under the fixed 0.18 and need it
(``tests/flows/test_detect_folder.py::test_wahrsis_folder``); ``min_class_fraction`` is a
guard, not tuned. [2] ``clear_fraction`` is not tuned either: it is the default's share of
the clear level of the camera the default was set on (0.18 / 0.30, SWIMCAT's and SWIMSEG's
camera), so that the camera reference only lowers the threshold of paler cameras."""

_RANGE = (-0.3, 0.6)
"""Histogram range of the normalised ratio [1] (clear sky about 0.1-0.45, cloud -0.1-0.15)."""


@dataclass(frozen=True)
class CameraReference:
    """What is known of one camera from its own images.

    Attributes
    ----------
    threshold : float
        Cloud threshold on (B - R) / (B + R) [1] for this camera.
    images : int
        Images it was built from (0: the fixed default).
    pooled_threshold : float or None
        The pooled minimum-cross-entropy threshold (before the clear-level rule and bounds).
    clear_level : float or None
        Median ratio of the pooled pixels above the threshold (the camera's clear sky) [1].
    clear_brightness : float or None
        Median brightness (mean of R, G, B) of those pixels, where the samples carry it.
    """

    threshold: float
    images: int = 0
    pooled_threshold: float | None = None
    clear_level: float | None = None
    clear_brightness: float | None = None


def otsu_threshold(values: np.ndarray, *, bins: int = 256,
                   value_range: tuple[float, float] = _RANGE) -> tuple[float, float]:
    """Otsu's threshold of a sample and its separability ``eta`` (Otsu 1979).

    Returns
    -------
    (threshold, eta) : (float, float)
        ``eta = sigma_between^2 / sigma_total^2`` in [0, 1]; NaN threshold and 0 for fewer than
        two distinct values.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    lo, hi = value_range
    if v.size < 2 or np.ptp(v) == 0:
        return float("nan"), 0.0
    h, e = np.histogram(np.clip(v, lo, hi), bins=bins, range=(lo, hi))
    c = 0.5 * (e[1:] + e[:-1])
    p = h / h.sum()
    w0 = np.cumsum(p)
    m = np.cumsum(p * c)
    mt = m[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        sb = (mt * w0 - m) ** 2 / (w0 * (1.0 - w0))
    sb[~np.isfinite(sb)] = 0.0
    # the middle of the maximum's plateau (two separate modes: the middle of the gap)
    top = np.flatnonzero(sb >= sb.max() * (1.0 - 1e-9))
    k = int(top[len(top) // 2])
    var = float(np.sum(p * (c - mt) ** 2))
    # the threshold is the upper edge of the lower class's last bin
    return float(e[k + 1]), float(sb[k] / var) if var > 0 else 0.0


def histogram_dip(values: np.ndarray, threshold: float, *, bins: int = 64,
                  value_range: tuple[float, float] = _RANGE, smooth_bins: float = 1.5
                  ) -> float:
    """Depth of the valley at ``threshold``: the smoothed histogram's lowest count between
    the highest peak below and the highest peak above it, over the lower of the two peaks
    (0: two separate modes, 1: no valley, e.g. a flat or one-sided histogram)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    lo, hi = value_range
    h, e = np.histogram(np.clip(v, lo, hi), bins=bins, range=(lo, hi))
    x = np.arange(-4, 5)
    k = np.exp(-0.5 * (x / smooth_bins) ** 2)
    hs = np.convolve(h.astype(np.float64), k / k.sum(), mode="same")
    j = int(np.clip(np.searchsorted(e, threshold) - 1, 1, bins - 2))
    a = int(np.argmax(hs[:j]))
    b = j + int(np.argmax(hs[j:]))
    peak = min(hs[a], hs[b])
    if peak <= 0:
        return 1.0
    return float(hs[a:b + 1].min() / peak)


def split_stats(values: np.ndarray, threshold: float) -> tuple[float, float]:
    """(share of the smaller side, gap between the two sides' means) of a split of
    ``values`` at ``threshold`` (0, 0 when one side is empty)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    lo = v < threshold
    n_lo = int(np.count_nonzero(lo))
    if n_lo == 0 or n_lo == v.size:
        return 0.0, 0.0
    return (min(n_lo, v.size - n_lo) / v.size,
            float(v[~lo].mean() - v[lo].mean()))


def is_bimodal(eta: float, dip: float, side: float, gap: float, *,
               min_separability: float = ADAPTIVE_DEFAULTS["min_separability"],
               max_dip: float = ADAPTIVE_DEFAULTS["max_dip"],
               min_class_fraction: float = ADAPTIVE_DEFAULTS["min_class_fraction"],
               min_mode_gap: float = ADAPTIVE_DEFAULTS["min_mode_gap"]) -> bool:
    """The bimodality test of :func:`image_threshold` on an image's Otsu statistics:
    separability ``eta``, valley depth ``dip`` (:func:`histogram_dip`), smaller side's share
    ``side`` and mean gap ``gap`` (:func:`split_stats`)."""
    return bool(eta >= min_separability and (max_dip >= 1.0 or dip <= max_dip)
                and side >= min_class_fraction and gap >= min_mode_gap)


def image_threshold(values: np.ndarray, camera_threshold: float, *,
                    min_separability: float = ADAPTIVE_DEFAULTS["min_separability"],
                    max_dip: float = ADAPTIVE_DEFAULTS["max_dip"],
                    max_image_shift: float = ADAPTIVE_DEFAULTS["max_image_shift"],
                    min_class_fraction: float = ADAPTIVE_DEFAULTS["min_class_fraction"],
                    min_mode_gap: float = ADAPTIVE_DEFAULTS["min_mode_gap"]
                    ) -> tuple[float, float, bool]:
    """The threshold of one image (module docstring, step 2): Otsu's where the histogram is
    bimodal (:func:`is_bimodal`: separability ``eta >= min_separability``, a valley at the
    threshold no higher than ``max_dip`` of the lower peak, :func:`histogram_dip`, at least
    ``min_class_fraction`` of the values on each side and the two sides' means at least
    ``min_mode_gap`` apart), else the camera's.

    Otsu's separability alone does not tell two modes from one wide one (a flat histogram,
    such as a clear sky's smooth zenith-to-horizon gradient, has eta = 0.75; a Gaussian 0.64),
    hence the valley test; nor a real second mode from a small outlying cluster (the blue
    fringe of a lens rim, 2 % of the circle of the over-exposed WAHRSIS frame, split off
    from the whole sky and cloud: cloud fraction 0.96), hence the class-size test; nor sky and
    cloud from two shades of one cloud (a patch of one SWIMCAT category), hence the gap.

    Returns
    -------
    (threshold, eta, bimodal)
    """
    t, eta = otsu_threshold(values)
    if not np.isfinite(t) or eta < min_separability:
        return float(camera_threshold), eta, False
    dip = histogram_dip(values, t) if max_dip < 1.0 else 0.0
    side, gap = split_stats(values, t)
    if not is_bimodal(eta, dip, side, gap, min_separability=min_separability,
                      max_dip=max_dip, min_class_fraction=min_class_fraction,
                      min_mode_gap=min_mode_gap):
        return float(camera_threshold), eta, False
    return float(np.clip(t, camera_threshold - max_image_shift,
                         camera_threshold + max_image_shift)), eta, True


def reference_sample(image: np.ndarray, sky: np.ndarray | None = None, *,
                     encoding: Encoding = "display", n: int = 20_000,
                     seed: int = 0, with_brightness: bool = False) -> np.ndarray:
    """Up to ``n`` sky values of (B - R) / (B + R) of one image, for :func:`camera_reference`
    (a fixed-seed random subset, so the reference does not depend on the call order); with
    ``with_brightness`` an (m, 2) array of the ratio and the brightness (mean of R, G, B)."""
    lam = nrbr(image, encoding=encoding)
    ok = np.isfinite(lam) if sky is None else (np.asarray(sky, bool) & np.isfinite(lam))
    idx = np.flatnonzero(ok.ravel())
    if idx.size > n:
        idx = np.sort(np.random.default_rng(seed).choice(idx, size=n, replace=False))
    v = lam.ravel()[idx].astype(np.float32)
    if not with_brightness:
        return v
    b = _brightness(image).ravel()[idx]
    return np.column_stack([v, b]).astype(np.float32)


def _brightness(image: np.ndarray) -> np.ndarray:
    """Mean of R, G, B [image units], (h, w) float32."""
    return np.asarray(image)[..., :3].astype(np.float32).mean(axis=2)


def camera_reference(samples: Iterable[np.ndarray], *,
                     default: float = ADAPTIVE_DEFAULTS["default"],
                     max_camera_shift: float = ADAPTIVE_DEFAULTS["max_camera_shift"],
                     min_images: int = ADAPTIVE_DEFAULTS["min_images"],
                     clear_fraction: float = ADAPTIVE_DEFAULTS["clear_fraction"]
                     ) -> CameraReference:
    """The camera's threshold from the samples of its images (module docstring, step 1).

    Parameters
    ----------
    samples : iterable of ndarray
        One :func:`reference_sample` per image of the camera (each weighted equally).
    default : float
        Threshold without enough images [1].
    max_camera_shift : float
        Bound of the camera threshold around ``default`` [1].
    min_images : int
        Images needed.
    clear_fraction : float
        The threshold is ``min(default, clear_fraction * c)``, ``c`` the median of the pooled
        values above the pooled threshold (module docstring, step 1); 0: the pooled
        threshold itself, bounded.
    """
    arrs = [np.asarray(s, np.float64) for s in samples]
    arrs = [a.reshape(-1, 2) if a.ndim == 2 else a.reshape(-1, 1) for a in arrs]
    arrs = [a[np.isfinite(a).all(axis=1)] for a in arrs]
    arrs = [a for a in arrs if a.shape[0] >= 10]
    if len(arrs) < min_images:
        return CameraReference(float(default), len(arrs), None)
    k = min(a.shape[0] for a in arrs)
    both = all(a.shape[1] == 2 for a in arrs)
    rows = np.concatenate([a[:: max(1, a.shape[0] // k)][:k, : (2 if both else 1)]
                           for a in arrs])
    pooled = rows[:, 0]
    try:
        t = min_cross_entropy_threshold(np.clip(pooled, *_RANGE))
    except ValueError:
        return CameraReference(float(default), len(arrs), None)
    t_pool = float(t)
    if clear_fraction > 0 and max_camera_shift > 0:
        sky_side = pooled >= t_pool
        if int(sky_side.sum()) < 10:
            return CameraReference(float(default), len(arrs), t_pool)
        t = min(float(default), clear_fraction * float(np.median(pooled[sky_side])))
    tb = float(np.clip(t, default - max_camera_shift, default + max_camera_shift))
    up = pooled >= tb
    enough = int(up.sum()) >= 10
    return CameraReference(tb, len(arrs), t_pool,
                           float(np.median(pooled[up])) if enough else None,
                           float(np.median(rows[up, 1])) if enough and both else None)


IMAGE_RULE = ("min_separability", "max_dip", "max_image_shift", "min_class_fraction",
              "min_mode_gap", "thick_depth", "dark_ratio", "min_clear_fraction")
"""The keywords of the per-image rule (:func:`classify_ratio`; defaults in
:data:`ADAPTIVE_DEFAULTS`) that :func:`detect_adaptive` passes on."""


def detect_adaptive(image: np.ndarray, *, sky: np.ndarray | None = None,
                    encoding: Encoding = "display",
                    reference: CameraReference | float | None = None,
                    sun_mask: np.ndarray | None = None, sun_class: int = CLEAR,
                    default: float = ADAPTIVE_DEFAULTS["default"],
                    return_info: bool = False, **rule: float):
    """Per-camera and per-image thresholds on (B - R) / (B + R) (module docstring).

    Parameters
    ----------
    image : ndarray (h, w, 3)
        8-bit codes or linear radiance (``encoding``).
    sky : ndarray (h, w) bool, optional
        Pixels to classify (the rest 255); default every finite pixel.
    reference : CameraReference or float, optional
        The camera's threshold (:func:`camera_reference`); default ``default``.
    sun_mask : ndarray (h, w) bool, optional
        Sun disc and glare: classified ``sun_class`` (where inside ``sky``), not thresholded.
    default : float
        The threshold without a camera reference [1].
    **rule : float
        The per-image rule, any of :data:`IMAGE_RULE` (default :data:`ADAPTIVE_DEFAULTS`):
        ``min_separability, max_dip, max_image_shift, min_class_fraction, min_mode_gap``, the
        bimodality tests and bound of the image threshold (:func:`image_threshold`);
        ``thick_depth, dark_ratio, min_clear_fraction``, the thin / thick rule (module
        docstring, step 3). Another keyword is a ``TypeError``.
    return_info : bool
        Also return ``{"threshold", "camera_threshold", "eta", "bimodal"}``.

    Returns
    -------
    ndarray (h, w) uint8
        0 clear, 1 thin, 2 thick, 255 not sky (and the info dict when ``return_info``).
    """
    unknown = sorted(set(rule) - set(IMAGE_RULE))
    if unknown:
        raise TypeError(f"detect_adaptive() got unexpected keyword arguments {unknown} (the "
                        f"rule takes {', '.join(IMAGE_RULE)})")
    dark_ratio = rule.get("dark_ratio", ADAPTIVE_DEFAULTS["dark_ratio"])
    lam = nrbr(image, encoding=encoding)
    ok = np.isfinite(lam)
    if sky is not None:
        ok &= np.asarray(sky, bool)
    t_cam = (default if reference is None else
             reference.threshold if isinstance(reference, CameraReference) else float(reference))
    is_ref = isinstance(reference, CameraReference)
    clear_level = reference.clear_level if is_ref else None
    out, info = classify_ratio(lam, ok, sun_mask, t_cam, sun_class=sun_class,
                               brightness=_brightness(image) if dark_ratio > 0 else None,
                               clear_brightness=reference.clear_brightness if is_ref else None,
                               clear_level=clear_level, **rule)
    return (out, info) if return_info else out


def classify_ratio(lam: np.ndarray, ok: np.ndarray, sun_mask: np.ndarray | None,
                   camera_threshold: float, *, sun_class: int = CLEAR,
                   min_separability: float = ADAPTIVE_DEFAULTS["min_separability"],
                   max_dip: float = ADAPTIVE_DEFAULTS["max_dip"],
                   max_image_shift: float = ADAPTIVE_DEFAULTS["max_image_shift"],
                   min_class_fraction: float = ADAPTIVE_DEFAULTS["min_class_fraction"],
                   min_mode_gap: float = ADAPTIVE_DEFAULTS["min_mode_gap"],
                   thick_depth: float = ADAPTIVE_DEFAULTS["thick_depth"],
                   min_clear_fraction: float = ADAPTIVE_DEFAULTS["min_clear_fraction"],
                   clear_level: float | None = None, brightness: np.ndarray | None = None,
                   dark_ratio: float = ADAPTIVE_DEFAULTS["dark_ratio"],
                   clear_brightness: float | None = None) -> tuple[np.ndarray, dict]:
    """Steps 2-4 of the module docstring on a ratio image ``lam`` (sky pixels ``ok``;
    ``brightness`` the image's mean of R, G, B for the ``dark_ratio`` rule):
    (classes, {"threshold", "camera_threshold", "eta", "bimodal", "thick_threshold",
    "dark_threshold"})."""
    sun = np.zeros(lam.shape, bool) if sun_mask is None else (np.asarray(sun_mask, bool) & ok)
    vals = lam[ok & ~sun]
    t, eta, bimodal = image_threshold(vals[:: max(1, vals.size // 200_000)], camera_threshold,
                                      min_separability=min_separability, max_dip=max_dip,
                                      max_image_shift=max_image_shift,
                                      min_class_fraction=min_class_fraction,
                                      min_mode_gap=min_mode_gap)
    t_thick = thick_threshold(vals, t, thick_depth=thick_depth,
                              min_clear_fraction=min_clear_fraction, clear_level=clear_level)
    out = np.full(lam.shape, NOT_SKY, np.uint8)
    v = lam[ok]
    thick = v < t_thick
    b_dark = None
    if dark_ratio > 0 and brightness is not None:
        b_dark = dark_threshold(brightness[ok & ~sun], vals, t, dark_ratio=dark_ratio,
                                min_clear_fraction=min_clear_fraction,
                                clear_brightness=clear_brightness)
        if b_dark is not None:
            thick |= brightness[ok] < b_dark
    out[ok] = np.where(v < t, np.where(thick, THICK, THIN), CLEAR).astype(np.uint8)
    out[sun] = sun_class
    return out, {"threshold": t, "camera_threshold": float(camera_threshold), "eta": eta,
                 "bimodal": bimodal, "thick_threshold": t_thick, "dark_threshold": b_dark}


def dark_threshold(brightness: np.ndarray, values: np.ndarray, threshold: float, *,
                   dark_ratio: float = ADAPTIVE_DEFAULTS["dark_ratio"],
                   min_clear_fraction: float = ADAPTIVE_DEFAULTS["min_clear_fraction"],
                   clear_brightness: float | None = None) -> float | None:
    """The brightness below which cloud is thick (module docstring, step 3): ``dark_ratio``
    times the median brightness of the clear values (ratio at least ``threshold``) where
    they are at least ``min_clear_fraction`` of ``values``, else ``dark_ratio *
    clear_brightness``, else None (no rule). ``brightness`` and ``values`` are the same
    pixels."""
    b = np.asarray(brightness)
    v = np.asarray(values)
    clear = v >= threshold
    n = int(np.count_nonzero(clear))
    if v.size and n >= max(10, min_clear_fraction * v.size):
        return float(dark_ratio * np.median(b[clear]))
    if clear_brightness is not None:
        return float(dark_ratio * clear_brightness)
    return None


def thick_threshold(values: np.ndarray, threshold: float, *,
                    thick_depth: float = ADAPTIVE_DEFAULTS["thick_depth"],
                    min_clear_fraction: float = ADAPTIVE_DEFAULTS["min_clear_fraction"],
                    clear_level: float | None = None, default_span: float = 0.1) -> float:
    """The ratio below which cloud is thick (module docstring, step 3):
    ``T - thick_depth (c - T)``, ``c`` the median of the image's clear values where they are at
    least ``min_clear_fraction`` of ``values``, else ``clear_level``, else ``T + default_span``."""
    v = np.asarray(values)
    clear = v[v >= threshold]
    if v.size and clear.size >= max(10, min_clear_fraction * v.size):
        c = float(np.median(clear))
    elif clear_level is not None and clear_level > threshold:
        c = float(clear_level)
    else:
        c = threshold + default_span
    return float(threshold - thick_depth * max(c - threshold, 0.0))
