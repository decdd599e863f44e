"""Filtering of the scanline matches (seed section 5.4.1).

Section 5.4.1: the height maps of intra-scanline dynamic programming have vertical streaks where
the maximum path has vertical or horizontal segments, from occlusions (at cloud edges) or from a
patch of one image falsely matched with several consecutive rows of the other (in cloud cores);
"if these horizontal or vertical segments of the maximum path are filtered out, any occlusions
associated with these segments are properly filtered out", and the false matches with them.

A path that follows a smooth correspondence ``j(i)`` of local slope ``s = dj/di`` is a
staircase with about ``1 + s`` cells per row and ``1 + 1/s`` cells per column. A run longer
than that by more than ``margin`` cells is a horizontal (row run) or vertical (column run)
segment, and the match on it is removed. The expected slope comes from the geometry (the
correspondence of a layer at the nominal height, :func:`skycast.height.rectify.disparity_band`),
so the filter adapts to pairs whose rectified images have different scales along the columns.

References
----------
Urquhart, B. (2014), section 5.4.1.
"""

from __future__ import annotations

import numpy as np

from skycast.height.dp import ScanlineMatches

__all__ = ["expected_slope", "segment_filter"]


def expected_slope(k_mid: np.ndarray) -> np.ndarray:
    """Local slope ``dj/di = 1 + dk/di`` of the correspondence at the nominal height, (M, N).

    ``k_mid`` is the shift at the nominal height (:func:`skycast.height.rectify.disparity_band`);
    NaN where it is undefined; the slope is floored at 0.05.
    """
    g = np.gradient(np.asarray(k_mid, float), axis=0)
    return np.maximum(1.0 + g, 0.05)


def segment_filter(matches: ScanlineMatches, slope: np.ndarray, *, margin: int = 1,
                   min_score: float = 0.0) -> np.ndarray:
    """Matches that do not lie on a horizontal or vertical segment of the path (section 5.4.1).

    Parameters
    ----------
    matches : ScanlineMatches
    slope : ndarray (M, N), expected ``dj/di`` (:func:`expected_slope`)
    margin : int
        Extra path cells per row / column tolerated beyond the staircase of the expected slope.
    min_score : float
        Matches whose NCC is below this are removed as well.

    Returns
    -------
    ndarray (M, N) bool, matches kept.
    """
    s = np.where(np.isfinite(slope), slope, 1.0)
    max_h = np.ceil(1.0 + s) + margin
    max_v = np.ceil(1.0 + 1.0 / s) + margin
    with np.errstate(invalid="ignore"):
        keep = (matches.j >= 0) & (matches.hrun <= max_h) & (matches.vrun <= max_v) & \
            (matches.score >= min_score)
    return keep
