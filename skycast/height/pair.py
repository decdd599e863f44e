"""Inputs and outputs shared by the height methods: cameras, rectified images, results.

- :class:`StereoCamera`: a calibrated camera model and its position [m ENU].
- :func:`matching_image`: the image the methods match (log of the mean of R, G, B).
- :func:`cloud_mask`: a boolean cloud mask from a class raster (0 clear, 1 thin, 2 thick,
  255 not sky) or a boolean array.
- :func:`prepare_rectified`: pseudo-cameras (automatic views unless given), rectification and
  the rectified pseudo-images, validity and cloud masks of both cameras, and the disparity band.
- :func:`rectified_geometry`: what of that depends on the cameras and views only (the
  rectified pair, both sampling maps, the disparity band), kept in a small cache
  (:data:`GEOMETRY_CACHE`) so that a day of pairs of one calibrated camera pair computes it
  once per pseudo-view, not once per image pair.
- :class:`HeightResult`: dense heights on the rectified grid of camera 1 plus the point list,
  percentiles (table 5.1) and layers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError
from skycast.geometry.rays import angles_from_directions
from skycast.height.layers import Layer, height_percentiles
from skycast.height.pseudo_camera import PseudoView, auto_views, pseudo_camera
from skycast.height.rectify import (
    RectifiedPair,
    SamplingMap,
    disparity_band,
    pixel_directions,
    pseudo_image,
    rectify_pair,
    sampling_map,
)

__all__ = [
    "DEFAULT_HEIGHT_RANGE_M",
    "StereoCamera",
    "matching_image",
    "cloud_mask",
    "RectifiedImages",
    "prepare_rectified",
    "RectifiedGeometry",
    "rectified_geometry",
    "GeometryCache",
    "GEOMETRY_CACHE",
    "HeightResult",
    "fisheye_pixels",
]

DEFAULT_HEIGHT_RANGE_M = (250.0, 10_000.0)
"""Default search range of cloud base heights above the reference camera [m]."""


@dataclass(frozen=True)
class StereoCamera:
    """A calibrated sky camera of a stereo pair.

    Attributes
    ----------
    model : CameraModel
        Calibrated model (seed chapter 3) of the image as given to the method.
    position_enu_m : (3,) position [m] in the pair's ENU frame (origin: the reference camera).
    id : str
    """

    model: CameraModel
    position_enu_m: tuple[float, float, float]
    id: str = ""

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.position_enu_m, float).reshape(3)


def matching_image(image: np.ndarray) -> np.ndarray:
    """Matching image (H, W) float32: the natural log of the mean of R, G, B (or of a grey
    image); NaN where the input is NaN or not positive."""
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 3 and img.shape[-1] == 3:  # the float32 mean, without a strided reduction
        g = (img[..., 0] + img[..., 1] + img[..., 2]) / np.float32(3.0)
    else:
        g = img.mean(axis=-1) if img.ndim == 3 else img
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(g > 0, np.log(np.maximum(g, 1e-30)), np.nan).astype(np.float32)


def cloud_mask(cloud, shape: tuple[int, int], *, source: str = "cloud mask"
               ) -> tuple[np.ndarray, np.ndarray]:
    """(cloud, usable) boolean masks (H, W) from a class raster or a boolean mask.

    A uint8 class raster gives cloud = classes 1 and 2 and usable = not 255; a boolean mask is
    the cloud mask itself; None means every pixel is cloud (match the whole sky).
    """
    if cloud is None:
        return np.ones(shape, bool), np.ones(shape, bool)
    c = np.asarray(cloud)
    if c.shape != tuple(shape):
        raise BadInputError(source, f"mask shape {c.shape} differs from the image's {shape}")
    if c.dtype == bool:
        return c, np.ones(shape, bool)
    return (c == 1) | (c == 2), c != 255


@dataclass
class RectifiedImages:
    """Rectified pseudo-images of a pair and what the matching needs (all (M, N)).

    Attributes
    ----------
    pair : RectifiedPair
    img1, img2 : float32 matching images, NaN invalid
    valid1, valid2 : bool, sampled sky pixels
    cloud1, cloud2 : bool, cloud pixels (within valid)
    k_lo, k_hi : int32, band of shifts ``j - i`` for the height range
    k_mid : float64, shift at the nominal height
    rgb1, rgb2 : optional (M, N, 3) float32 rectified colour images (for figures)
    nominal_height_m : height the automatic views were centred for [m] (None: explicit views)
    """

    pair: RectifiedPair
    img1: np.ndarray
    img2: np.ndarray
    valid1: np.ndarray
    valid2: np.ndarray
    cloud1: np.ndarray
    cloud2: np.ndarray
    k_lo: np.ndarray
    k_hi: np.ndarray
    k_mid: np.ndarray
    height_range_m: tuple[float, float]
    rgb1: np.ndarray | None = None
    rgb2: np.ndarray | None = None
    nominal_height_m: float | None = None


@dataclass(frozen=True)
class RectifiedGeometry:
    """The image-independent part of :func:`prepare_rectified` (Algorithms 2-4): the rectified
    pair, each camera's sampling map (:func:`skycast.height.rectify.sampling_map`) and the
    disparity band (:func:`skycast.height.rectify.disparity_band`). Its arrays are read-only:
    one geometry serves every image pair of the same cameras and views."""

    pair: RectifiedPair
    map1: SamplingMap
    map2: SamplingMap
    k_lo: np.ndarray
    k_hi: np.ndarray
    k_mid: np.ndarray


class GeometryCache:
    """A small least-recently-used cache of image-independent stereo geometry keyed by the
    camera models, positions, views and search range (all hashable and immutable). Only
    values computed from the key are stored, so a hit returns what a fresh computation would
    (bit for bit); ``size`` entries at most (about 9 MB for a rectified geometry at 512 px
    pseudo-images, 11 MB for the dominant-height maps of a camera pair)."""

    def __init__(self, size: int = 8):
        import threading
        from collections import OrderedDict

        self.size = int(size)
        self._d: OrderedDict = OrderedDict()
        self._lock = threading.Lock()  # threads of one process share the cache
        self.hits = 0
        self.misses = 0

    def get(self, key, make):
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                self.hits += 1
                return self._d[key]
            self.misses += 1
        value = make()  # outside the lock: two threads may both compute a new key
        with self._lock:
            if self.size > 0:
                self._d[key] = value
                while len(self._d) > self.size:
                    self._d.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._d.clear()
            self.hits = self.misses = 0


GEOMETRY_CACHE = GeometryCache(8)
"""The process's cache of :func:`rectified_geometry` (``GEOMETRY_CACHE.size = 0`` turns it
off)."""


def _camera_key(camera: StereoCamera) -> tuple:
    return (camera.model, tuple(float(v) for v in camera.position))


def _readonly(*arrays):
    for a in arrays:
        a.setflags(write=False)


def rectified_geometry(camera1: StereoCamera, camera2: StereoCamera, views: tuple[PseudoView,
                       PseudoView], height_range_m: tuple[float, float], *,
                       cache: GeometryCache | None = GEOMETRY_CACHE) -> RectifiedGeometry:
    """Rectification (Algorithms 2-3), both cameras' sampling maps (Algorithm 4) and the
    disparity band of a pair of pseudo-views; through ``cache`` (None: computed afresh)."""
    v1, v2 = views
    hr = tuple(float(v) for v in height_range_m)

    def make() -> RectifiedGeometry:
        pair = rectify_pair(pseudo_camera(v1, camera1.position),
                            pseudo_camera(v2, camera2.position),
                            probe_height_m=float(np.sqrt(np.prod(hr))))
        m1 = sampling_map(camera1.model, pair, 1)
        m2 = sampling_map(camera2.model, pair, 2)
        k_lo, k_hi, k_mid = disparity_band(pair, hr)
        _readonly(m1.x, m1.y, m1.ok, m2.x, m2.y, m2.ok, k_lo, k_hi, k_mid)
        return RectifiedGeometry(pair, m1, m2, k_lo, k_hi, k_mid)

    if cache is None:
        return make()
    return cache.get(("rectified", _camera_key(camera1), _camera_key(camera2), v1, v2, hr),
                     make)


def _pixel_angle_deg(model: CameraModel, zenith_deg: float, azimuth_deg: float) -> float:
    """Radial angular size of a fisheye pixel at a direction [deg]."""
    z = np.array([zenith_deg, zenith_deg + 0.2])
    x, y = model.project(z, np.full(2, azimuth_deg))
    d = float(np.hypot(x[1] - x[0], y[1] - y[0]))
    return 0.2 / d if d > 0 else float(np.degrees(1.0 / model.alpha_x_px))


def _auto(camera1: StereoCamera, camera2: StereoCamera, height_range_m, max_zenith_deg,
          max_size_px, nominal_height_m) -> tuple[PseudoView, PseudoView, float]:
    """Automatic views, falling back to the range's geometric mean when the cameras share no
    sky at the nominal height."""
    src = f"pair {camera1.id}/{camera2.id}"
    kw = dict(height_range_m=height_range_m, max_zenith_deg=max_zenith_deg,
              max_size_px=max_size_px, source=src)
    try:
        v1, _ = auto_views(camera1.position, camera2.position,
                           nominal_height_m=nominal_height_m, **kw)
    except BadInputError:
        if nominal_height_m is None:
            raise
        nominal_height_m = None
        v1, _ = auto_views(camera1.position, camera2.position, **kw)
    d = np.array([v1.offset[0], v1.offset[1], 1.0]) @ pseudo_camera(v1, camera1.position).R
    ang = _pixel_angle_deg(camera1.model, *angles_from_directions(d))
    v1, v2 = auto_views(camera1.position, camera2.position, pixel_angle_deg=ang,
                        nominal_height_m=nominal_height_m, **kw)
    if nominal_height_m is None:
        nominal_height_m = float(np.sqrt(np.prod(height_range_m)))
    return v1, v2, float(nominal_height_m)


def prepare_rectified(image1: np.ndarray, image2: np.ndarray, camera1: StereoCamera,
                      camera2: StereoCamera, *, cloud1=None, cloud2=None,
                      height_range_m: tuple[float, float] = DEFAULT_HEIGHT_RANGE_M,
                      views: tuple[PseudoView, PseudoView] | None = None,
                      max_zenith_deg: float = 70.0, max_size_px: int = 512,
                      nominal_height_m: float | str | None = "gpm",
                      keep_rgb: bool = False) -> RectifiedImages:
    """Pseudo-cameras, rectification and rectified pseudo-images of a pair (Algorithms 2-4).

    Parameters
    ----------
    image1, image2 : ndarray (H, W) or (H, W, 3)
        Fisheye images (radiance or 8-bit codes; NaN invalid), each matching its camera model.
    camera1, camera2 : StereoCamera
    cloud1, cloud2 : class raster (uint8) or bool (H, W), optional (see :func:`cloud_mask`)
    height_range_m : (low, high) search range of heights [m ENU up]
    views : optional explicit pseudo-views; None: :func:`skycast.height.pseudo_camera.auto_views`
    max_zenith_deg : float
        Zenith limit of the automatic views [deg].
    max_size_px : int
        Longest side of automatic pseudo-images [px].
    nominal_height_m : float, "gpm" or None
        Height whose common sky the automatic views cover: ``"gpm"`` the level of a coarse
        whole-image search (:func:`skycast.height.gpm.dominant_height`), so that the views
        follow the clouds actually present; None the geometric mean of the range.
    keep_rgb : bool
        Also keep rectified colour images (figures).
    """
    c1m, u1 = cloud_mask(cloud1, image1.shape[:2], source=f"cloud mask of {camera1.id or 1}")
    c2m, u2 = cloud_mask(cloud2, image2.shape[:2], source=f"cloud mask of {camera2.id or 2}")
    if views is None:
        if nominal_height_m == "gpm":
            from skycast.height.gpm import dominant_height

            nominal_height_m = dominant_height(image1, image2, camera1, camera2, cloud1=cloud1,
                                               cloud2=cloud2, height_range_m=height_range_m,
                                               max_zenith_deg=max_zenith_deg)
        v1, v2, nominal = _auto(camera1, camera2, height_range_m, max_zenith_deg, max_size_px,
                                nominal_height_m)
    else:
        v1, v2 = views
    geo = rectified_geometry(camera1, camera2, (v1, v2), height_range_m)
    pair = geo.pair
    out = []
    for which, img, cam, cm, um, smap in ((1, image1, camera1, c1m, u1, geo.map1),
                                          (2, image2, camera2, c2m, u2, geo.map2)):
        g = matching_image(img)
        usable = um & np.isfinite(g)
        gi, ok = pseudo_image(g, cam.model, pair, which, valid=usable, sampling=smap)
        cl, okc = pseudo_image(cm.astype(np.uint8), cam.model, pair, which, nearest=True,
                               sampling=smap)
        rgb = None
        if keep_rgb and img.ndim == 3:
            rgb, _ = pseudo_image(np.asarray(img, np.float32), cam.model, pair, which,
                                  valid=usable, sampling=smap)
        out.append((gi, ok, ok & okc & (cl > 0), rgb))
    k_lo, k_hi, k_mid = geo.k_lo, geo.k_hi, geo.k_mid
    (g1, ok1, cl1, rgb1), (g2, ok2, cl2, rgb2) = out
    if not (ok1.any() and ok2.any()):
        raise BadInputError(f"pair {camera1.id}/{camera2.id}",
                            "no valid sky pixels in the pseudo-images")
    return RectifiedImages(pair, g1, g2, ok1, ok2, cl1, cl2, k_lo, k_hi, k_mid,
                           tuple(float(v) for v in height_range_m), rgb1, rgb2,
                           nominal if views is None else None)


def fisheye_pixels(pair: RectifiedPair, model: CameraModel, x_px: np.ndarray,
                   y_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fisheye pixel (x, y) of camera 1 seen at rectified pixels (x, y) of image 1."""
    d = pixel_directions(pair, 1, x_px, y_px)
    zen, az = angles_from_directions(d)
    return model.project(zen, az)


@dataclass
class HeightResult:
    """Heights of one image pair from one method.

    Attributes
    ----------
    method : str
    points_enu_m : ndarray (n, 3), triangulated cloud points [m ENU]
    rows, cols : ndarray (n,) int, their pixels in rectified image 1 (empty for ``gpm``)
    height_map_m : ndarray (M, N) float32 on rectified image 1, NaN where no height
    seconds : float, wall time of the method (pseudo-images, matching, triangulation) [s]
    layers : list of Layer, lowest first
    rectified : RectifiedImages or None
    info : dict, method-specific diagnostics (JSON-safe)
    """

    method: str
    points_enu_m: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    height_map_m: np.ndarray
    seconds: float
    layers: list[Layer] = field(default_factory=list)
    rectified: RectifiedImages | None = None
    info: dict = field(default_factory=dict)

    @property
    def heights_m(self) -> np.ndarray:
        """Height of every point above the reference camera [m], (n,)."""
        return self.points_enu_m[:, 2]

    def summary(self) -> dict:
        """The contract's fields: height_p20_m, height_p50_m, height_p80_m, n_points, method,
        seconds, and the layers (JSON-safe)."""
        out = height_percentiles(self.heights_m)
        out.update(method=self.method, seconds=float(self.seconds), layers=[
            {"height_m": lay.height_m, "p20_m": lay.p20_m, "p80_m": lay.p80_m,
             "fraction": lay.fraction, "n_points": lay.n_points} for lay in self.layers])
        return out
