"""Dense optical flow between cloud maps: OpenCV DIS and Farneback, pySTEPS' methods.

Beyond the seed's block matching (section 4.3): variational and dense optical flow give a
motion vector for every map cell. Chow et al. (2015) report 19-39 % lower errors for a
variational method than for block matching on sky images.

All functions take two cloud maps (rows along north, columns along east, NaN outside the view,
:mod:`skycast.motion.cloudmap`) and return the displacement field ``(2, rows, cols)`` in cells
per ``dt`` as ``(d_col, d_row)`` (east, north); :func:`field_to_velocity` turns it into
(u, v) m s-1 and :func:`representative_velocity` into one vector per image pair.

OpenCV needs 8-bit images: both maps are scaled together by their 1st-99th percentile and
missing cells are filled with the median (a static fill; the representative vector is taken
away from it, on textured cells inside the eroded view).

References
----------
Kroeger, T., Timofte, R., Dai, D., Van Gool, L. (2016). Fast optical flow using dense inverse
search. ECCV 2016, 471-488. doi:10.1007/978-3-319-46493-0_29
Farneback, G. (2003). Two-frame motion estimation based on polynomial expansion. SCIA 2003,
LNCS 2749, 363-370. doi:10.1007/3-540-45103-X_50
Pulkkinen, S. et al. (2019). Pysteps v1.0. Geosci. Model Dev. 12, 4185-4219.
doi:10.5194/gmd-12-4185-2019
Chow, C. W., Belongie, S., Kleissl, J. (2015). Cloud motion and stability estimation for
intra-hour solar forecasting. Solar Energy 115, 645-655. doi:10.1016/j.solener.2015.03.030
"""

from __future__ import annotations

import contextlib
import sys

import numpy as np

from skycast.errors import BadInputError

__all__ = ["to_uint8_pair", "dis_flow", "farneback_flow", "pysteps_flow", "field_to_velocity",
           "representative_velocity", "textured_cells", "pysteps_available"]


def _check(map0: np.ndarray, map1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(map0, dtype=np.float32)
    b = np.asarray(map1, dtype=np.float32)
    if a.shape != b.shape or a.ndim != 2:
        raise BadInputError("optical flow", f"maps must be 2-D and alike, got {a.shape}, "
                            f"{b.shape}")
    return a, b


def to_uint8_pair(map0: np.ndarray, map1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both maps scaled together to 0..255 (1st-99th percentile), NaN filled with the median."""
    a, b = _check(map0, map1)
    fin = np.concatenate([a[np.isfinite(a)], b[np.isfinite(b)]])
    if fin.size == 0:
        return np.zeros(a.shape, np.uint8), np.zeros(b.shape, np.uint8)
    lo, med, hi = np.percentile(fin, [1, 50, 99])
    scale = 255.0 / (hi - lo) if hi > lo else 1.0

    def conv(x):  # (x - lo) * scale clipped, in float64, in place
        y = np.where(np.isfinite(x), x, med)
        np.subtract(y, lo, out=y)
        np.multiply(y, scale, out=y)
        return np.clip(y, 0, 255, out=y).astype(np.uint8)

    return conv(a), conv(b)


def dis_flow(map0: np.ndarray, map1: np.ndarray, *, preset: str = "medium",
             patch_size: int | None = None, patch_stride: int | None = None) -> np.ndarray:
    """OpenCV dense inverse search (DIS) flow, (2, rows, cols) [cells per pair]."""
    import cv2

    presets = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
               "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
               "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}
    if preset not in presets:
        raise BadInputError("dis preset", f"unknown preset {preset!r} (valid: "
                            f"{', '.join(presets)})")
    a8, b8 = to_uint8_pair(map0, map1)
    dis = cv2.DISOpticalFlow_create(presets[preset])
    if patch_size:
        dis.setPatchSize(int(patch_size))
    if patch_stride:
        dis.setPatchStride(int(patch_stride))
    f = dis.calc(a8, b8, None)
    return np.moveaxis(f, -1, 0)


def farneback_flow(map0: np.ndarray, map1: np.ndarray, *, levels: int = 4,
                   winsize: int = 21, iterations: int = 4, poly_n: int = 7,
                   poly_sigma: float = 1.5) -> np.ndarray:
    """OpenCV Farneback polynomial-expansion flow, (2, rows, cols) [cells per pair]."""
    import cv2

    a8, b8 = to_uint8_pair(map0, map1)
    f = cv2.calcOpticalFlowFarneback(a8, b8, None, 0.5, int(levels), int(winsize),
                                     int(iterations), int(poly_n), float(poly_sigma), 0)
    return np.moveaxis(f, -1, 0)


def pysteps_available() -> bool:
    """Whether pySTEPS can be imported."""
    try:
        _pysteps_motion()
    except ImportError:
        return False
    return True


def _pysteps_motion():
    # pySTEPS prints where it found its configuration on stdout at import; keep stdout clean
    # (the CLI's --json contract) by sending that line to stderr
    if "pysteps" not in sys.modules:
        try:
            with contextlib.redirect_stdout(sys.stderr):
                import pysteps  # noqa: F401
        except ImportError:
            raise ImportError("the pysteps-* motion methods need the optional package pysteps "
                              "(pip install 'skycast[pysteps]')") from None
    from pysteps import motion

    return motion


_PYSTEPS_VERBOSE = frozenset({"lucaskanade", "vet", "darts"})
"""pySTEPS motion methods that take a ``verbose`` option (printing progress by default)."""


def pysteps_flow(map0: np.ndarray, map1: np.ndarray, *, method: str = "lucaskanade",
                 **options) -> np.ndarray:
    """A pySTEPS motion method (``lucaskanade``, ``vet``, ``proesmans``, ``darts``) on the pair.

    Missing cells are filled with the smallest value (pySTEPS' convention for no echo).
    Returns (2, rows, cols) [cells per pair], (x = east, y = north).
    """
    a, b = _check(map0, map1)
    lo = np.nanmin(np.concatenate([a[np.isfinite(a)], b[np.isfinite(b)], [0.0]]))
    stack = np.stack([np.where(np.isfinite(a), a, lo), np.where(np.isfinite(b), b, lo)])
    motion = _pysteps_motion()
    fn = motion.get_method(method)
    if method in _PYSTEPS_VERBOSE:  # pySTEPS' own registry picks the method; quiet it
        options.setdefault("verbose", False)
    with contextlib.redirect_stdout(sys.stderr):
        v = fn(stack.astype(float), **options)
    return np.asarray(v, dtype=np.float32)


def field_to_velocity(field: np.ndarray, dt_s: float, spacing_m: float) -> np.ndarray:
    """(2, rows, cols) displacement [cells per dt] -> (u, v) [m s-1] (east, north)."""
    return np.asarray(field, dtype=np.float32) * np.float32(spacing_m / dt_s)


def textured_cells(map0: np.ndarray, *, erode_px: int | None = None, quantile: float = 0.6
                   ) -> np.ndarray:
    """Cells where motion is observable: inside the eroded view, gradient above its quantile.

    ``erode_px`` (default: an eighth of the smaller map side) keeps away from the view's rim,
    where the static fill beyond it pulls dense flow toward zero (on the twin, 6 cells left a
    3-5 % speed deficit, 32 of 256 cells about 1 %, docs/MOTION.md).
    The gradient magnitude (Sobel on the map smoothed by 1 cell) is compared with its
    ``quantile`` over the view, so clear sky and flat overcast do not vote.
    """
    import cv2

    a = np.asarray(map0, dtype=np.float32)
    ok = np.isfinite(a)
    if not ok.any():
        return ok
    if erode_px is None:
        erode_px = max(3, min(a.shape) // 8)
    inner = cv2.erode(ok.astype(np.uint8), np.ones((2 * erode_px + 1,) * 2, np.uint8)) > 0
    # the median of the non-NaN cells (np.nanmedian's value, without its copy and mask)
    f = np.where(ok, a, np.float32(np.median(a[~np.isnan(a)])))
    f = cv2.GaussianBlur(f, (0, 0), 1.0)
    g = np.hypot(cv2.Sobel(f, cv2.CV_32F, 1, 0), cv2.Sobel(f, cv2.CV_32F, 0, 1))
    if not inner.any():
        return inner
    thr = np.quantile(g[inner], quantile)
    return inner & (g > max(thr, 1e-6))


def representative_velocity(velocity: np.ndarray, map0: np.ndarray
                            ) -> tuple[float, float, int]:
    """Median (u, v) [m s-1] over the textured cells of ``map0`` and their number."""
    sel = textured_cells(map0)
    n = int(sel.sum())
    if n == 0:
        return np.nan, np.nan, 0
    return float(np.median(velocity[0][sel])), float(np.median(velocity[1][sel])), n
