"""Whole-image height search: the georeferenced projection method (GPM, seed section 5.1.1).

Nguyen and Kleissl (2014) project the saturation images of two sky imagers onto georeferenced
horizontal planes at successive heights and take the height with the smallest root mean square
matching error: first every 100 m, then a binary search to 1 m. Here the plane is sampled on a
fixed grid of camera 1's view (horizontal-plane coordinates ``tan(zenith) (sin az, cos az)``
within ``max_zenith_deg``), so camera 1's image is sampled once; for a height ``h`` the grid's
points on the plane ``up = h`` (:func:`skycast.geometry.rays.layer_intersection` geometry) are
looked up in camera 2 (:func:`skycast.geometry.rays.layer_to_angles`, then the calibrated
camera model). The error is the RMS difference over the pixels valid in both images and cloudy
in either (zero-mean differences for grey matching images, whose scale differs between
cameras; the HSV saturation of colour images is scale-free). The binary search halves the
interval around the best 100 m level, keeping the half on the lower side of
``err(m - 0.5) < err(m + 0.5)``, down to ``tol_m``.

A single height is the method's premise: every cloud pixel of the common view gets it.

References
----------
Urquhart, B. (2014), section 5.1.1.
Nguyen, D. A., Kleissl, J. (2014). Stereographic methods for cloud base height determination
using two sky imagers. Solar Energy 107, 495-509. doi:10.1016/j.solener.2014.05.005
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from skycast.errors import BadInputError
from skycast.geometry.rays import layer_to_angles
from skycast.height.layers import separate_layers
from skycast.height.pair import (
    DEFAULT_HEIGHT_RANGE_M,
    HeightResult,
    StereoCamera,
    cloud_mask,
    matching_image,
)

__all__ = ["saturation", "GpmGrid", "gpm_grid", "grid_geometry", "gpm_error", "gpm_search",
           "height_gpm", "dominant_height"]


def saturation(image: np.ndarray) -> np.ndarray:
    """HSV saturation ``1 - min / max`` of an RGB image (H, W, 3) -> (H, W) float32; NaN where
    max <= 0 or the input is NaN."""
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 3 and img.shape[-1] == 3:  # one compiled pass, the same float32 values
        out = np.empty(img.shape[:2], np.float32)
        _saturation3(np.ascontiguousarray(img), out)
        return out
    mx = img.max(axis=-1)
    mn = img.min(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mx > 0, 1.0 - mn / mx, np.nan).astype(np.float32)


@njit(cache=True)
def _saturation3(img, out):  # pragma: no cover - compiled
    """:func:`saturation` of a float32 (H, W, 3) image into ``out``: float32 ``min / max``
    (correctly rounded, as numpy's), NaN where a channel is NaN or ``max <= 0``."""
    h, w, _ = img.shape
    for i in range(h):
        for j in range(w):
            r = img[i, j, 0]
            g = img[i, j, 1]
            b = img[i, j, 2]
            if r != r or g != g or b != b:
                out[i, j] = np.nan
                continue
            mx = max(r, g, b)
            mn = min(r, g, b)
            out[i, j] = np.float32(1.0) - mn / mx if mx > 0 else np.nan


class GpmGrid:
    """Camera 1's image sampled on a horizontal-plane grid, ready for height trials."""

    def __init__(self, u: np.ndarray, v: np.ndarray, g1: np.ndarray, ok1: np.ndarray,
                 cloud1: np.ndarray, image2: np.ndarray, ok_img2: np.ndarray,
                 cloud_img2: np.ndarray, camera1: StereoCamera, camera2: StereoCamera,
                 zero_mean: bool, maps2: dict | None = None):
        self.u, self.v = u, v
        self.g1, self.ok1, self.cloud1 = g1, ok1, cloud1
        self.image2, self.ok_img2, self.cloud_img2 = image2, ok_img2, cloud_img2
        self.camera1, self.camera2 = camera1, camera2
        self.zero_mean = zero_mean
        self.maps2 = maps2 if maps2 is not None else {}

    def points(self, height_m: float) -> np.ndarray:
        """ENU points (G, G, 3) of the grid on the plane ``up = height_m``."""
        c1 = self.camera1.position
        dh = height_m - c1[2]
        return np.stack([c1[0] + dh * self.u, c1[1] + dh * self.v,
                         np.full_like(self.u, height_m)], axis=-1)

    def map2(self, height_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera 2's pixels (x, y float32, -10 outside) of the grid's points at a height and
        where they exist (bool); from ``maps2`` when the height is there (image-independent:
        the cameras and the grid only)."""
        hit = self.maps2.get(float(height_m))
        if hit is not None:
            return hit
        p = self.points(height_m)
        zen, az = layer_to_angles(self.camera2.position, p[..., 0], p[..., 1], height_m)
        ok = zen < 89.0
        x, y = self.camera2.model.project(np.where(ok, zen, 0.0), np.where(ok, az, 0.0))
        ok &= np.isfinite(x) & np.isfinite(y)
        mx = np.where(ok, x, -10).astype(np.float32)
        my = np.where(ok, y, -10).astype(np.float32)
        return mx, my, ok

    def sample2(self, height_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera 2's matching image, validity and cloud at the grid's points at a height."""
        import cv2

        mx, my, ok = self.map2(height_m)
        g = cv2.remap(self.image2, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                      borderValue=0)
        v = cv2.remap(self.ok_img2, mx, my, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
        c = cv2.remap(self.cloud_img2, mx, my, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
        return g, ok & v, c


def gpm_grid(image1: np.ndarray, image2: np.ndarray, camera1: StereoCamera,
             camera2: StereoCamera, *, cloud1=None, cloud2=None, grid_px: int = 256,
             max_zenith_deg: float = 70.0, channel: str = "auto",
             geometry: tuple | None = None) -> GpmGrid:
    """Sample camera 1 on the grid and prepare camera 2 (module docstring).

    ``channel``: ``"saturation"`` (HSV saturation, Nguyen and Kleissl), ``"log"`` (the log grey
    matching image, zero-mean errors) or ``"auto"`` (saturation for colour images).
    ``geometry``: :func:`grid_geometry` of the same cameras, grid and zenith limit (its camera
    2 maps then serve the trials at its levels).
    """
    import cv2

    if channel == "auto":
        channel = "saturation" if image1.ndim == 3 and image2.ndim == 3 else "log"
    if channel not in ("saturation", "log"):
        raise ValueError(f"channel must be 'saturation', 'log' or 'auto', got {channel!r}")
    conv = saturation if channel == "saturation" else matching_image
    imgs = []
    for img, cam, cl in ((image1, camera1, cloud1), (image2, camera2, cloud2)):
        g = conv(img)
        cm, um = cloud_mask(cl, img.shape[:2], source=f"cloud mask of {cam.id}")
        ok = um & np.isfinite(g)
        imgs.append((np.where(ok, g, 0.0).astype(np.float32), ok.astype(np.uint8),
                     (cm & ok).astype(np.uint8)))
    u, v, mx, my, inside = (geometry or _grid_map1(camera1, grid_px, max_zenith_deg))[:5]
    (a1, o1, c1), (a2, o2, c2) = imgs
    g1 = cv2.remap(a1, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ok1 = inside & (cv2.remap(o1, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=0) > 0)
    cl1 = cv2.remap(c1, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=0) > 0
    return GpmGrid(u, v, g1, ok1, cl1 & ok1, a2, o2, c2, camera1, camera2, channel == "log",
                   None if geometry is None else geometry[5])


def _grid_map1(camera1: StereoCamera, grid_px: int, max_zenith_deg: float) -> tuple:
    """The horizontal-plane grid (u, v) and camera 1's pixels of it (x, y float32, -10
    outside; inside bool)."""
    t = np.tan(np.radians(max_zenith_deg))
    ax = np.linspace(-t, t, grid_px)
    u, v = np.meshgrid(ax, -ax)  # columns east, rows north at the top
    zen = np.degrees(np.arctan(np.hypot(u, v)))
    az = np.degrees(np.arctan2(u, v)) % 360.0
    inside = zen <= max_zenith_deg
    x, y = camera1.model.project(np.where(inside, zen, 0.0), az)
    inside &= np.isfinite(x) & np.isfinite(y)
    mx = np.where(inside, x, -10).astype(np.float32)
    my = np.where(inside, y, -10).astype(np.float32)
    return u, v, mx, my, inside


def grid_geometry(camera1: StereoCamera, camera2: StereoCamera, grid_px: int,
                  max_zenith_deg: float, levels_m) -> tuple:
    """The image-independent part of :func:`gpm_grid` and of the trials at ``levels_m``:
    ``(u, v, x1, y1, inside1, {level: camera 2's map})``, through
    :data:`skycast.height.pair.GEOMETRY_CACHE` (the same cameras, grid and levels give the
    same maps, so a day of pairs of one camera pair computes them once)."""
    from skycast.height.pair import GEOMETRY_CACHE, _camera_key

    levels = tuple(float(h) for h in levels_m)

    def make() -> tuple:
        u, v, mx, my, inside = _grid_map1(camera1, grid_px, max_zenith_deg)
        probe = GpmGrid(u, v, None, None, None, None, None, None, camera1, camera2, False)
        maps2 = {h: probe.map2(h) for h in levels}
        for a in (u, v, mx, my, inside, *(x for m in maps2.values() for x in m)):
            a.setflags(write=False)
        return u, v, mx, my, inside, maps2

    key = ("gpm", _camera_key(camera1), _camera_key(camera2), int(grid_px),
           float(max_zenith_deg), levels)
    return GEOMETRY_CACHE.get(key, make)


def gpm_error(grid: GpmGrid, height_m: float, *, min_pixels: int = 100) -> float:
    """RMS matching error of the two images projected to the plane at ``height_m``."""
    g2, ok2, c2 = grid.sample2(height_m)
    m = grid.ok1 & ok2 & (grid.cloud1 | c2)
    if m.sum() < min_pixels:
        return np.inf
    d = grid.g1[m].astype(np.float64) - g2[m]
    if grid.zero_mean:
        d = d - d.mean()
    return float(np.sqrt(np.mean(d * d)))


def gpm_search(grid: GpmGrid, height_range_m: tuple[float, float], *, step_m: float = 100.0,
               tol_m: float = 1.0) -> tuple[float, dict]:
    """Levels every ``step_m``, then a binary search to ``tol_m`` (section 5.1.1).

    Returns the height [m] and ``{"levels_m", "errors", "evaluations"}``.
    """
    lo, hi = (float(v) for v in height_range_m)
    levels = np.arange(lo, hi + 0.5 * step_m, step_m)
    errs = np.array([gpm_error(grid, h) for h in levels])
    if not np.isfinite(errs).any():
        raise BadInputError(f"pair {grid.camera1.id}/{grid.camera2.id}",
                            "the cameras see no common cloud at any height of the range")
    b = int(np.nanargmin(np.where(np.isfinite(errs), errs, np.nan)))
    a_m = max(lo, levels[b] - step_m)
    b_m = min(hi, levels[b] + step_m)
    n_eval = len(levels)
    while b_m - a_m > tol_m:
        mid = 0.5 * (a_m + b_m)
        e_lo = gpm_error(grid, mid - 0.25 * tol_m)
        e_hi = gpm_error(grid, mid + 0.25 * tol_m)
        n_eval += 2
        if e_lo < e_hi:
            b_m = mid
        else:
            a_m = mid
    return 0.5 * (a_m + b_m), {"levels_m": levels.tolist(), "errors": errs.tolist(),
                               "evaluations": n_eval}


def height_gpm(image1: np.ndarray, image2: np.ndarray, camera1: StereoCamera,
               camera2: StereoCamera, *, cloud1=None, cloud2=None,
               height_range_m: tuple[float, float] = DEFAULT_HEIGHT_RANGE_M,
               step_m: float = 100.0, tol_m: float = 1.0, grid_px: int = 256,
               max_zenith_deg: float = 70.0, channel: str = "auto") -> HeightResult:
    """One cloud height for the image pair by the GPM of Nguyen and Kleissl (section 5.1.1).

    The points are the grid cells of camera 1's view that are cloud and seen by both cameras at
    the found height; ``height_map_m`` is on that grid (rows north, columns east).
    """
    t0 = time.perf_counter()
    grid = gpm_grid(image1, image2, camera1, camera2, cloud1=cloud1, cloud2=cloud2,
                    grid_px=grid_px, max_zenith_deg=max_zenith_deg, channel=channel)
    h, info = gpm_search(grid, height_range_m, step_m=step_m, tol_m=tol_m)
    _, ok2, _ = grid.sample2(h)
    sel = grid.cloud1 & ok2
    pts = grid.points(h)[sel]
    hm = np.where(sel, np.float32(h), np.float32(np.nan)).astype(np.float32)
    rows, cols = np.nonzero(sel)
    info.update(height_m=h, grid_px=grid_px, channel="log" if grid.zero_mean else "saturation")
    return HeightResult("gpm", pts, rows, cols, hm, time.perf_counter() - t0,
                        separate_layers(pts[:, 2]), None, info)


def dominant_height(image1: np.ndarray, image2: np.ndarray, camera1: StereoCamera,
                    camera2: StereoCamera, *, cloud1=None, cloud2=None,
                    height_range_m: tuple[float, float] = DEFAULT_HEIGHT_RANGE_M,
                    ratio: float = 1.05, grid_px: int = 128, max_zenith_deg: float = 70.0
                    ) -> float | None:
    """The GPM level (log-spaced by ``ratio``) that best aligns the two images [m], None when
    no level has enough common pixels. A coarse, fast version of :func:`gpm_search` used to
    point the pseudo-cameras (:func:`skycast.height.pair.prepare_rectified`)."""
    lo, hi = (float(v) for v in height_range_m)
    levels = lo * ratio ** np.arange(int(np.ceil(np.log(hi / lo) / np.log(ratio))) + 1)
    trials = np.minimum(levels, hi)
    geo = grid_geometry(camera1, camera2, grid_px, max_zenith_deg, trials)
    grid = gpm_grid(image1, image2, camera1, camera2, cloud1=cloud1, cloud2=cloud2,
                    grid_px=grid_px, max_zenith_deg=max_zenith_deg, geometry=geo)
    errs = np.array([gpm_error(grid, h) for h in trials])
    if not np.isfinite(errs).any():
        return None
    return float(min(levels[int(np.argmin(errs))], hi))
