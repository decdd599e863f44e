"""The seed's dense stereo: NCC along rectified columns, scanline DP, filters, triangulation.

:func:`height_dp` chains section 5.3: pseudo-cameras and rectified pseudo-images
(:func:`skycast.height.pair.prepare_rectified`), the 41 x 41 NCC scores inside the physical
height band (:mod:`skycast.height.ncc`), the maximum path of Algorithm 5 in every column
(:mod:`skycast.height.dp`), the segment filter of section 5.4.1 (:mod:`skycast.height.filters`),
sub-pixel rows from the scores' parabola, and triangulation (:mod:`skycast.height.triangulate`).
The score volume (int16 fixed point) is computed and matched in blocks of columns whose size
keeps it under ``memory_mb``.

References
----------
Urquhart, B. (2014), sections 5.3.1-5.3.6 and 5.4.1, Algorithms 2-5.
"""

from __future__ import annotations

import time

import numpy as np

from skycast.height.dp import ScanlineMatches, match_block
from skycast.height.filters import expected_slope, segment_filter
from skycast.height.layers import separate_layers
from skycast.height.ncc import DEFAULT_WINDOW, ncc_block, prepare_ncc
from skycast.height.pair import (
    DEFAULT_HEIGHT_RANGE_M,
    HeightResult,
    RectifiedImages,
    StereoCamera,
    prepare_rectified,
)
from skycast.height.triangulate import triangulate_pair

__all__ = ["height_dp", "match_rectified", "points_from_rows"]


def match_rectified(rect: RectifiedImages, *, window: int = DEFAULT_WINDOW,
                    min_std: float = 0.01, outside_score: float = -1.0,
                    memory_mb: float = 256.0) -> ScanlineMatches:
    """NCC volume and Algorithm 5 over every column of a rectified pair, block by block."""
    m, n = rect.img1.shape
    prep = prepare_ncc(rect.img1, rect.img2, rect.valid1, rect.valid2, window=window,
                       min_std=min_std, need1=rect.cloud1, need2=rect.cloud2)
    band = rect.k_lo <= rect.k_hi
    out = ScanlineMatches(m, n)
    if not band.any():
        return out
    kspan = int(rect.k_hi[band].max() - rect.k_lo[band].min() + 1)
    block = int(max(8, min(n, memory_mb * 2**20 / (2.0 * m * max(kspan, 1)))))
    buffer = np.empty(block * m * kspan, np.int16)
    for c0 in range(0, n, block):
        c1 = min(n, c0 + block)
        if not (band[:, c0:c1] & rect.cloud1[:, c0:c1]).any():
            continue
        vol, kmin = ncc_block(prep, rect.k_lo, rect.k_hi, c0, c1, buffer=buffer, unscored=0.0,
                              quantize=True)
        match_block(vol, kmin, rect.k_lo, rect.k_hi, c0, out, outside_score=outside_score)
    return out


def points_from_rows(rect: RectifiedImages, rows: np.ndarray, cols: np.ndarray,
                     row2: np.ndarray, *, triangulation: str = "optimal",
                     max_ray_distance_m: float = 100.0
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate matches (row i, column c) of image 1 with sub-pixel rows of image 2.

    Returns the points (n, 3) kept, their rows and columns, and the ray distances [m]; points
    outside the height range (with 10 % slack) are dropped.
    """
    x1 = np.c_[cols.astype(float), rows.astype(float)]
    x2 = np.c_[cols.astype(float), row2]
    pts, dist, ok = triangulate_pair(rect.pair, x1, x2, method=triangulation,
                                     max_ray_distance_m=max_ray_distance_m)
    lo, hi = rect.height_range_m
    with np.errstate(invalid="ignore"):
        ok &= (pts[:, 2] >= 0.9 * lo) & (pts[:, 2] <= 1.1 * hi)
    return pts[ok], rows[ok], cols[ok], dist[ok]


def _height_map(shape, rows, cols, heights) -> np.ndarray:
    hm = np.full(shape, np.nan, np.float32)
    hm[rows, cols] = heights
    return hm


def height_dp(image1: np.ndarray, image2: np.ndarray, camera1: StereoCamera,
              camera2: StereoCamera, *, cloud1=None, cloud2=None,
              height_range_m: tuple[float, float] = DEFAULT_HEIGHT_RANGE_M, views=None,
              max_zenith_deg: float = 70.0, max_size_px: int = 512,
              nominal_height_m: float | str | None = "gpm", window: int = DEFAULT_WINDOW, min_std: float = 0.01, min_score: float = 0.5,
              margin: int = 1, outside_score: float = -1.0, triangulation: str = "optimal",
              max_ray_distance_m: float = 100.0, memory_mb: float = 256.0,
              keep_rectified: bool = True, keep_rgb: bool = False) -> HeightResult:
    """Dense cloud heights by the seed's dynamic programming stereo (section 5.3).

    Parameters
    ----------
    image1, image2, camera1, camera2, cloud1, cloud2, height_range_m, views, max_zenith_deg,
    max_size_px, nominal_height_m
        See :func:`skycast.height.pair.prepare_rectified` and the contract in
        :mod:`skycast.height.interface`.
    window : int
        NCC window side [px] (the seed's 41).
    min_std : float
        Smallest window standard deviation of the log intensity (texture) that is scored.
    min_score : float
        Matches with a lower NCC are dropped.
    margin : int
        Segment filter tolerance (:func:`skycast.height.filters.segment_filter`).
    outside_score : float
        DP score of cells outside a pixel's height band.
    triangulation : ``"optimal"`` (Hartley-Sturm) or ``"midpoint"``
    max_ray_distance_m : float
        Largest distance between the two rays of a match [m].
    memory_mb : float
        Budget of one block of the NCC volume [MiB].
    keep_rectified : bool
        Keep the rectified images in the result (figures, diagnostics).
    keep_rgb : bool
        Also rectify the colour images.

    Returns
    -------
    HeightResult
    """
    t0 = time.perf_counter()
    rect = prepare_rectified(image1, image2, camera1, camera2, cloud1=cloud1, cloud2=cloud2,
                             height_range_m=height_range_m, views=views,
                             max_zenith_deg=max_zenith_deg, max_size_px=max_size_px,
                             nominal_height_m=nominal_height_m, keep_rgb=keep_rgb)
    t1 = time.perf_counter()
    matches = match_rectified(rect, window=window, min_std=min_std, outside_score=outside_score,
                              memory_mb=memory_mb)
    t2 = time.perf_counter()
    keep = segment_filter(matches, expected_slope(rect.k_mid), margin=margin,
                          min_score=min_score) & rect.cloud1
    rows, cols = np.nonzero(keep)
    n_matched = int((matches.j >= 0).sum())
    pts, rows, cols, dist = points_from_rows(rect, rows, cols, matches.row2[rows, cols],
                                             triangulation=triangulation,
                                             max_ray_distance_m=max_ray_distance_m)
    t3 = time.perf_counter()
    hm = _height_map(rect.img1.shape, rows, cols, pts[:, 2])
    info = {"n_cloud_pixels": int(rect.cloud1.sum()), "n_matched": n_matched,
            "n_after_filter": int(keep.sum()), "pseudo_image_px": list(rect.img1.shape),
            "seconds_rectify": t1 - t0, "seconds_match": t2 - t1,
            "seconds_triangulate": t3 - t2, "nominal_height_m": rect.nominal_height_m,
            "views": [rect.pair.cam1.view.to_dict(), rect.pair.cam2.view.to_dict()]}
    return HeightResult("dp", pts, rows, cols, hm, time.perf_counter() - t0,
                        separate_layers(pts[:, 2]), rect if keep_rectified else None, info)
