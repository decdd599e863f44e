"""OpenCV semi-global block matching on the same rectified pair (an alternative to Algorithm 5).

The rectified pseudo-images of :func:`skycast.height.pair.prepare_rectified` (epipolar lines
along columns) are transposed so that OpenCV's ``StereoSGBM`` (Hirschmueller 2008) matches
along rows. Both images are mapped to 8 bits with the same linear map of the log intensity
(1st to 99th percentile of the valid pixels of both). The physical band of shifts ``k = j - i``
becomes the SGBM disparity range ``d = k_max - k`` in ``[0, K)`` after padding both images
(left image by ``a`` columns, right by ``b`` with ``a - b = k_max``), so every pixel's whole
range lies inside the padded image (OpenCV leaves pixels whose range leaves the image
unmatched). Disparities come in 1/16 px. Matches are kept on cloud pixels of image 1 inside
their own band, then triangulated like the DP's (:func:`skycast.height.dense.points_from_rows`).

References
----------
Hirschmueller, H. (2008). Stereo processing by semiglobal matching and mutual information. IEEE
TPAMI 30(2), 328-341. doi:10.1109/TPAMI.2007.1166
OpenCV ``cv::StereoSGBM`` (https://docs.opencv.org/4.x/d2/d85/classcv_1_1StereoSGBM.html).
"""

from __future__ import annotations

import time

import numpy as np

from skycast.height.dense import _height_map, points_from_rows
from skycast.height.layers import separate_layers
from skycast.height.pair import (
    DEFAULT_HEIGHT_RANGE_M,
    HeightResult,
    RectifiedImages,
    StereoCamera,
    prepare_rectified,
)

__all__ = ["to_uint8_pair", "sgbm_rows", "height_sgbm"]


def to_uint8_pair(img1: np.ndarray, img2: np.ndarray, valid1: np.ndarray, valid2: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Both matching images on one 8-bit scale (1st-99th percentile of the valid pixels)."""
    vals = np.concatenate([img1[valid1], img2[valid2]])
    if vals.size == 0:
        return np.zeros(img1.shape, np.uint8), np.zeros(img2.shape, np.uint8)
    lo, hi = np.percentile(vals, [1, 99])
    scale = 255.0 / max(hi - lo, 1e-9)
    out = []
    for img, v in ((img1, valid1), (img2, valid2)):
        u = np.clip((np.nan_to_num(img, nan=lo) - lo) * scale, 0, 255)
        out.append(np.where(v, u, 0).astype(np.uint8))
    return out[0], out[1]


def sgbm_rows(rect: RectifiedImages, *, block_size: int = 9, uniqueness: int = 10,
              speckle_window: int = 100, speckle_range: int = 2, mode: str = "sgbm"
              ) -> np.ndarray:
    """Matched rows of image 2 for every pixel of rectified image 1 (NaN: none), (M, N)."""
    import cv2

    band = rect.k_lo <= rect.k_hi
    m, n = rect.img1.shape
    if not band.any():
        return np.full((m, n), np.nan)
    kmin = int(rect.k_lo[band].min())
    kmax = int(rect.k_hi[band].max())
    ndisp = int(np.ceil((kmax - kmin + 1) / 16.0) * 16)
    b = max(0, ndisp - 1 - kmax)
    a = b + kmax
    width = max(a, b) + m + 1
    u1, u2 = to_uint8_pair(rect.img1, rect.img2, rect.valid1, rect.valid2)
    left = np.zeros((n, width), np.uint8)
    right = np.zeros((n, width), np.uint8)
    left[:, a:a + m] = u1.T
    right[:, b:b + m] = u2.T
    modes = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH,
             "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY}
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=ndisp, blockSize=block_size,
        P1=8 * block_size * block_size, P2=32 * block_size * block_size, disp12MaxDiff=1,
        uniquenessRatio=uniqueness, speckleWindowSize=speckle_window,
        speckleRange=speckle_range, preFilterCap=63, mode=modes[mode])
    disp = matcher.compute(left, right).astype(np.float64) / 16.0  # (n, width)
    d = disp[:, a:a + m].T  # (m, n), rows of image 1
    k = np.where(d >= 0, kmax - d, np.nan)
    rows = np.arange(m)[:, None] + k
    with np.errstate(invalid="ignore"):
        ok = band & (k >= rect.k_lo) & (k <= rect.k_hi) & rect.valid1
    return np.where(ok, rows, np.nan)


def height_sgbm(image1: np.ndarray, image2: np.ndarray, camera1: StereoCamera,
                camera2: StereoCamera, *, cloud1=None, cloud2=None,
                height_range_m: tuple[float, float] = DEFAULT_HEIGHT_RANGE_M, views=None,
                max_zenith_deg: float = 70.0, max_size_px: int = 512,
                nominal_height_m: float | str | None = "gpm", block_size: int = 9,
                uniqueness: int = 10, speckle_window: int = 100, speckle_range: int = 2,
                mode: str = "sgbm", triangulation: str = "optimal",
                max_ray_distance_m: float = 100.0, keep_rectified: bool = True,
                keep_rgb: bool = False) -> HeightResult:
    """Dense cloud heights by OpenCV StereoSGBM on the rectified pair (module docstring).
    """
    t0 = time.perf_counter()
    rect = prepare_rectified(image1, image2, camera1, camera2, cloud1=cloud1, cloud2=cloud2,
                             height_range_m=height_range_m, views=views,
                             max_zenith_deg=max_zenith_deg, max_size_px=max_size_px,
                             nominal_height_m=nominal_height_m, keep_rgb=keep_rgb)
    t1 = time.perf_counter()
    row2 = sgbm_rows(rect, block_size=block_size, uniqueness=uniqueness,
                     speckle_window=speckle_window, speckle_range=speckle_range, mode=mode)
    t2 = time.perf_counter()
    keep = np.isfinite(row2) & rect.cloud1
    rows, cols = np.nonzero(keep)
    pts, rows, cols, _ = points_from_rows(rect, rows, cols, row2[rows, cols],
                                          triangulation=triangulation,
                                          max_ray_distance_m=max_ray_distance_m)
    t3 = time.perf_counter()
    info = {"n_cloud_pixels": int(rect.cloud1.sum()), "n_matched": int(keep.sum()),
            "pseudo_image_px": list(rect.img1.shape), "seconds_rectify": t1 - t0,
            "seconds_match": t2 - t1, "seconds_triangulate": t3 - t2,
            "nominal_height_m": rect.nominal_height_m,
            "views": [rect.pair.cam1.view.to_dict(), rect.pair.cam2.view.to_dict()]}
    return HeightResult("sgbm", pts, rows, cols, _height_map(rect.img1.shape, rows, cols,
                                                             pts[:, 2]),
                        time.perf_counter() - t0, separate_layers(pts[:, 2]),
                        rect if keep_rectified else None, info)
