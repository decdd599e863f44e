"""Fixed-threshold cloud detection and the hybrid adaptive threshold (seed section 4.2.1).

Every method returns a class raster (0 clear, 1 thin, 2 thick, 255 not sky). A fixed method has
two thresholds on one feature: beyond ``thin`` a pixel is cloud, beyond ``thick`` thick cloud.
The thin / thick split of a single colour feature is crude (seed fig. 4.3: the thin histogram
overlaps both others); the clear-sky library (:mod:`skycast.detect.csl`) is the method built
for it.

Default thresholds depend on the encoding (:mod:`skycast.detect.features`): for 8-bit display
images the cloud threshold R / B = 0.6 of Long et al. (2006), equivalently (B - R) / (B + R) =
0.25 of Li et al. (2011); for linear HDR radiance R / B = 0.62 (seed fig. 4.1: clusters with
mean RBR above 0.62 are the cloud), raised to 0.7 for the brighter aerosol-laden skies the
twin's haze levels reach. The thick thresholds and the saturation thresholds are this
project's choices (chosen on twin truth, not on real labelled images), listed in
:data:`DEFAULT_THRESHOLDS`.

``hyta``: the hybrid thresholding algorithm of Li et al. (2011): the normalised ratio
(B - R) / (B + R) of the sky pixels; an image whose ratio has a standard deviation at most
0.03 is unimodal (all clear or all cloud) and takes the fixed threshold 0.25, otherwise the
threshold is the minimum-cross-entropy threshold of the ratio's histogram (Li and Lee 1993).
It needs neither calibration nor solar geometry.

References
----------
Long, C. N., Sabburg, J. M., Calbo, J. and Pages, D. (2006). Retrieving cloud characteristics
from ground-based daytime color all-sky images. J. Atmos. Oceanic Technol. 23, 633-652.
doi:10.1175/JTECH1875.1
Li, Q., Lu, W. and Yang, J. (2011). A hybrid thresholding algorithm for cloud detection on
ground-based color images. J. Atmos. Oceanic Technol. 28, 1286-1296.
doi:10.1175/JTECH-D-11-00009.1
Li, C. H. and Lee, C. K. (1993). Minimum cross entropy thresholding. Pattern Recognition 26,
617-625. doi:10.1016/0031-3203(93)90115-D
Souza-Echer, M. P. et al. (2006). A simple method for the assessment of the cloud cover state
in high-latitude regions by a ground-based digital camera. J. Atmos. Oceanic Technol. 23,
437-447. doi:10.1175/JTECH1833.1
"""

from __future__ import annotations

import numpy as np

from skycast.detect import CLEAR, NOT_SKY, THICK, THIN
from skycast.detect.features import Encoding, nrbr, rbr, saturation

__all__ = ["DEFAULT_THRESHOLDS", "classify_two_thresholds", "detect_rbr", "detect_nrbr",
           "detect_saturation", "detect_hyta", "hyta_threshold",
           "min_cross_entropy_threshold"]

DEFAULT_THRESHOLDS: dict[str, dict[str, tuple[float, float]]] = {
    # feature: {encoding: (thin, thick)}; "above" features rise with cloud, "below" fall
    "rbr": {"display": (0.60, 0.80), "linear": (0.70, 0.85)},
    "nrbr": {"display": (0.25, 0.11), "linear": (0.176, 0.081)},
    "saturation": {"display": (0.25, 0.10), "linear": (0.16, 0.06)},
}
"""(thin, thick) thresholds per feature and encoding (module docstring)."""

_RISES = {"rbr": True, "nrbr": False, "saturation": False}


def _sky(shape: tuple[int, int], sky: np.ndarray | None) -> np.ndarray:
    if sky is None:
        return np.ones(shape, bool)
    sky = np.asarray(sky, bool)
    if sky.shape != shape:
        raise ValueError(f"sky mask shape {sky.shape} does not match the image {shape}")
    return sky


def classify_two_thresholds(value: np.ndarray, thin: float, thick: float, *, rises: bool,
                            sky: np.ndarray | None = None) -> np.ndarray:
    """Class raster from one feature and two thresholds, (h, w) uint8.

    ``rises=True``: cloud where ``value > thin``, thick where ``value > thick``; ``False``: the
    same with ``<``. NaN values and pixels outside ``sky`` are 255.
    """
    v = np.asarray(value, dtype=np.float32)
    sky = _sky(v.shape, sky) & np.isfinite(v)
    with np.errstate(invalid="ignore"):
        cloud = v > thin if rises else v < thin
        thick_m = v > thick if rises else v < thick
    # thick wins over thin, thin over clear; the pixels off the sky last (whole-array passes,
    # the same raster as assigning the three classes through the masks in turn)
    out = cloud.view(np.uint8) * np.uint8(THIN - CLEAR) + np.uint8(CLEAR)
    np.putmask(out, thick_m, THICK)
    np.putmask(out, ~sky, NOT_SKY)
    return out


def _fixed(feature: str, values: np.ndarray, encoding: Encoding, thin, thick, sky):
    d_thin, d_thick = DEFAULT_THRESHOLDS[feature][encoding]
    return classify_two_thresholds(values, d_thin if thin is None else thin,
                                   d_thick if thick is None else thick,
                                   rises=_RISES[feature], sky=sky)


def detect_rbr(image: np.ndarray, *, sky: np.ndarray | None = None,
               encoding: Encoding = "display", thin: float | None = None,
               thick: float | None = None) -> np.ndarray:
    """Fixed red-blue-ratio thresholds (section 4.2.1): cloud above ``thin``, thick above
    ``thick`` (defaults in :data:`DEFAULT_THRESHOLDS`). (h, w, 3) -> (h, w) uint8."""
    return _fixed("rbr", rbr(image, encoding=encoding), encoding, thin, thick, sky)


def detect_nrbr(image: np.ndarray, *, sky: np.ndarray | None = None,
                encoding: Encoding = "display", thin: float | None = None,
                thick: float | None = None) -> np.ndarray:
    """Fixed thresholds on (B - R) / (B + R) (Li et al. 2011): cloud below ``thin`` (0.25 for
    8-bit images), thick below ``thick``. (h, w, 3) -> (h, w) uint8."""
    return _fixed("nrbr", nrbr(image, encoding=encoding), encoding, thin, thick, sky)


def detect_saturation(image: np.ndarray, *, sky: np.ndarray | None = None,
                      encoding: Encoding = "display", thin: float | None = None,
                      thick: float | None = None) -> np.ndarray:
    """Fixed thresholds on the saturation of eq. 4.1 (Souza-Echer et al. 2006): cloud below
    ``thin``, thick below ``thick``. (h, w, 3) -> (h, w) uint8."""
    return _fixed("saturation", saturation(image, encoding=encoding), encoding, thin, thick, sky)


def _finite(values) -> np.ndarray:
    """The finite values of a sample as a flat float64 array (no copy when all are finite)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    ok = np.isfinite(v)
    return v if ok.all() else v[ok]


def min_cross_entropy_threshold(values: np.ndarray, *, bins: int = 256,
                                max_iter: int = 100) -> float:
    """Minimum-cross-entropy threshold of a sample (Li and Lee 1993, iterative form).

    ``t_{n+1} = (mu_b - mu_a) / (ln mu_b - ln mu_a)`` with ``mu_a``, ``mu_b`` the histogram
    means below and above ``t_n``, started from the mean; the values are shifted to be positive
    first (the criterion needs positive grey levels) and the threshold shifted back.

    Parameters
    ----------
    values : ndarray
        Finite sample (any shape).

    Returns
    -------
    float
        The threshold, in the units of ``values``.
    """
    v = _finite(values)
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 0.0)
    if v.size < 2 or hi == lo:
        raise ValueError("min_cross_entropy_threshold needs at least two distinct values")
    hist, edges = np.histogram(v, bins=bins, range=(lo, hi))
    centres = 0.5 * (edges[:-1] + edges[1:]) - lo + (hi - lo) / bins  # > 0
    h = hist.astype(np.float64)
    t = float(np.sum(h * centres) / np.sum(h))
    for _ in range(max_iter):
        below = centres <= t
        ma, mb = h[below].sum(), h[~below].sum()
        if ma == 0 or mb == 0:
            break
        mu_a = float(np.sum(h[below] * centres[below]) / ma)
        mu_b = float(np.sum(h[~below] * centres[~below]) / mb)
        if mu_a <= 0 or mu_b <= 0 or mu_a == mu_b:
            break
        t_new = (mu_b - mu_a) / (np.log(mu_b) - np.log(mu_a))
        if abs(t_new - t) < 1e-6 * (hi - lo):
            t = t_new
            break
        t = t_new
    return float(t + lo - (hi - lo) / bins)


def detect_hyta(image: np.ndarray, *, sky: np.ndarray | None = None,
                encoding: Encoding = "display", unimodal_std: float = 0.03,
                fixed: float = 0.25, thick_offset: float = 0.14) -> np.ndarray:
    """Hybrid fixed / minimum-cross-entropy threshold on (B - R) / (B + R) (Li et al. 2011).

    Unimodal images (standard deviation of the ratio over the sky <= ``unimodal_std``) use the
    ``fixed`` threshold, others the minimum-cross-entropy threshold T. Cloud where the ratio is
    below T; thick cloud where it is below ``T - thick_offset`` (this project's split of the
    binary method: 0.14 in the ratio takes R / B from 0.6 to about 0.8).

    Needs no calibration and no solar geometry. (h, w, 3) -> (h, w) uint8.
    """
    lam = nrbr(image, encoding=encoding)
    sk = _sky(lam.shape, sky) & np.isfinite(lam)
    vals = lam[sk]
    if vals.size < 2:
        return classify_two_thresholds(lam, fixed, fixed - thick_offset, rises=False, sky=sk)
    t, _ = hyta_threshold(vals, unimodal_std=unimodal_std, fixed=fixed)
    return classify_two_thresholds(lam, t, t - thick_offset, rises=False, sky=sk)


def hyta_threshold(values: np.ndarray, *, unimodal_std: float = 0.03,
                   fixed: float = 0.25) -> tuple[float, float]:
    """The hybrid threshold of Li et al. (2011) on sky values of (B - R) / (B + R), and their
    standard deviation: ``fixed`` when the standard deviation is at most ``unimodal_std``,
    else the minimum-cross-entropy threshold."""
    v = _finite(values)
    sd = float(np.std(v)) if v.size else 0.0
    if v.size < 2 or sd <= unimodal_std or np.ptp(v) == 0:
        return float(fixed), sd
    return min_cross_entropy_threshold(v[:: max(1, v.size // 200_000)]), sd
