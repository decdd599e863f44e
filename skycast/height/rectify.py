"""Column-wise epipolar rectification and pseudo-image construction (seed 5.3.4-5.3.5).

- :func:`column_rectification` (Algorithm 2): a projective transform ``H`` that sends the
  epipole to infinity along the image ``y`` axis, so epipolar lines are image columns.
- :func:`fundamental_matrix`: ``F = [e_2]_x P_2 P_1^+`` (eq. 13 of section 5.3.4).
- :func:`rescale_columns` (Algorithm 3): ``H_s`` so that paired epipolar lines share a column.
- :func:`rectify_pair`: both steps for a pair of pseudo-cameras, giving the rectified camera
  matrices ``P^ = H_s H K R [I | -C]`` (eq. 5.11) and the pixel -> world-ray homographies.
- :func:`pseudo_image` (Algorithm 4): sample a fisheye image at the pseudo-pixels' rays through
  the calibrated camera model (:class:`skycast.camera.model.CameraModel`), bilinearly with
  ``cv2.remap``.
- :func:`disparity_band`: for every pixel of rectified image 1 the rows of rectified image 2
  where its match can lie for cloud heights in a physical range (rays and layers of
  :mod:`skycast.geometry.rays`).

Deviation from Algorithm 2 as printed: its step 4 (``H = T^-1 R^T G R T``) undoes the rotation
of step 2, which puts the epipole at infinity along the direction it had from ``x_o``; that is
the image ``y`` axis only when the epipole already lies on the column through ``x_o`` (the
seed's geometry). Here the rotation is kept (``H = T^-1 G R T``), so ``H e ~ (0, 1, 0)`` for
any view azimuth, as the algorithm's own statement requires. A second deviation: when the two
rectified images would traverse their epipolar lines in opposite directions (cameras looking
toward each other), image 2 is flipped vertically so that the ordering constraint of the
dynamic programming (section 5.3.6) holds.

References
----------
Urquhart, B. (2014), sections 5.3.4-5.3.5, Algorithms 2-4, eqs. 5.10-5.11.
Hartley, R., Zisserman, A. (2004). Multiple View Geometry in Computer Vision, 2nd ed., sections
9.2 and 11.12. doi:10.1017/CBO9780511811685
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError
from skycast.geometry.rays import angles_from_directions, layer_intersection
from skycast.height.pseudo_camera import PseudoCamera

__all__ = [
    "column_rectification",
    "skew",
    "camera_center",
    "fundamental_matrix",
    "rescale_columns",
    "RectifiedPair",
    "rectify_pair",
    "pixel_directions",
    "SamplingMap",
    "sampling_map",
    "pseudo_image",
    "disparity_band",
]


def column_rectification(epipole: np.ndarray, center_xy_px: tuple[float, float]) -> np.ndarray:
    """Algorithm 2: H (3, 3) with ``H e ~ (0, 1, 0)`` (epipolar lines along columns).

    Parameters
    ----------
    epipole : (3,) homogeneous epipole in the image [px].
    center_xy_px : (x_o, y_o), the point kept in place (the image centre) [px].

    Returns
    -------
    ndarray (3, 3), ``H[2, 2] > 0``; the rotation of step 2 is kept (module docstring).
    """
    e = np.asarray(epipole, dtype=float).reshape(3)
    if e[2] < 0:
        e = -e
    xo, yo = center_xy_px
    T = np.array([[1.0, 0.0, -xo], [0.0, 1.0, -yo], [0.0, 0.0, 1.0]])
    et = T @ e
    phi = np.arctan2(et[0], et[1])
    c, s = np.cos(phi), np.sin(phi)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    er = Rz @ et
    if abs(er[1]) < 1e-12 * max(1.0, abs(er[2])):
        raise BadInputError("rectification", "epipole at the image centre: the cameras look "
                            "along their baseline, which cannot be rectified")
    G = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -er[2] / er[1], 1.0]])
    H = np.linalg.inv(T) @ G @ Rz @ T
    return H * np.sign(H[2, 2])


def skew(v: np.ndarray) -> np.ndarray:
    """[v]_x, the 3 x 3 skew-symmetric matrix of the cross product."""
    a, b, c = np.asarray(v, float).reshape(3)
    return np.array([[0.0, -c, b], [c, 0.0, -a], [-b, a, 0.0]])


def camera_center(P: np.ndarray) -> np.ndarray:
    """Homogeneous camera centre (4,): the right null space of P (eq. 5.10)."""
    _, _, vt = np.linalg.svd(np.asarray(P, float))
    c = vt[-1]
    return c / c[3] if abs(c[3]) > 1e-12 else c


def fundamental_matrix(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """F = [e2]_x P2 P1^+ with e2 = P2 C1 (eq. 13): ``x2^T F x1 = 0``; scaled to unit norm."""
    e2 = P2 @ camera_center(P1)
    F = skew(e2) @ P2 @ np.linalg.pinv(P1)
    return F / np.linalg.norm(F)


def rescale_columns(F: np.ndarray, width_px: int, height_px: int, *, lines_in_image2: bool,
                    n_columns: int = 5) -> np.ndarray:
    """Algorithm 3: H_s remapping the other image's columns so paired epipolar lines share a
    column.

    Parameters
    ----------
    F : fundamental matrix of the rectified pair (epipolar lines are columns in both images).
    width_px, height_px : N, M of the pseudo-images.
    lines_in_image2 : bool
        True (``theta_1 <= theta_2`` in the seed): lines ``F x_i`` in image 2, and ``H_s`` is
        applied to camera 2; False: lines ``F^T x_i`` in image 1, ``H_s`` for camera 1.
    n_columns : int
        Columns whose epipolar lines are matched (>= 3).

    Returns
    -------
    ndarray (3, 3) ``[[a, 0, b], [0, w, 0], [c, 0, d]]``.

    Notes
    -----
    The seed maps the four corners ``y_i = (-l_w, row of x_i) -> x_i`` by DLT, an affine
    rescaling of the columns. When the two rectifying transforms of Algorithm 2 differ (verged
    cameras), the columns of the two images are related by a 1-D *projective* map, which four
    corners on two columns cannot fix: here the map ``x' = (a x + b) / (c x + d)`` is fitted to
    the epipolar lines of ``n_columns`` columns (exact for any rectified pair, the seed's affine
    rescaling when ``c = 0``); rows are scaled by ``w / (c x + d)``, 1 at the centre column.
    """
    xs = np.linspace(0.0, width_px - 1.0, max(3, n_columns))
    pts = np.c_[xs, np.full(xs.size, (height_px - 1) / 2.0), np.ones(xs.size)]
    lines = (pts @ F.T) if lines_in_image2 else (pts @ F)
    # a column line a x + c = 0: the column is -c / a
    cols = -lines[:, 2] / lines[:, 0]
    # (a y + b) - x (c y + d) = 0 for each pair (y = cols, x = xs), homogeneous in (a, b, c, d)
    A = np.c_[cols, np.ones(xs.size), -xs * cols, -xs]
    _, _, vt = np.linalg.svd(A)
    a, b, c, d = vt[-1]
    if abs(c) < 1e-15 * max(abs(a), 1.0):
        c = 0.0
    xc = (width_px - 1) / 2.0
    # the image-2 column that lands on the centre: keep rows unscaled there
    x2c = (d * xc - b) / (a - c * xc)
    w = c * x2c + d
    H = np.array([[a, 0.0, b], [0.0, w, 0.0], [c, 0.0, d]])
    return H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H


@dataclass(frozen=True)
class RectifiedPair:
    """Two rectified pseudo-cameras whose epipolar lines are the same columns.

    Attributes
    ----------
    cam1, cam2 : PseudoCamera
        The pseudo-cameras before rectification.
    H1, H2 : (3, 3)
        Full image transforms (Algorithm 2, Algorithm 3 and the vertical flip): rectified pixel
        = ``H_n`` x pseudo-camera pixel.
    P1, P2 : (3, 4)
        Rectified camera matrices ``H_n K_n R_n [I | -C_n]`` (eq. 5.11 with ``H_s``).
    F : (3, 3) fundamental matrix of the rectified pair.
    flipped : bool
        Image 2 was flipped vertically to keep the ordering constraint (module docstring).
    """

    cam1: PseudoCamera
    cam2: PseudoCamera
    H1: np.ndarray = field(repr=False)
    H2: np.ndarray = field(repr=False)
    P1: np.ndarray = field(repr=False)
    P2: np.ndarray = field(repr=False)
    F: np.ndarray = field(repr=False)
    flipped: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of both rectified images."""
        return self.cam1.shape

    @property
    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        return self.cam1.center_enu_m, self.cam2.center_enu_m


def _project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) of ENU points (..., 3); NaN behind the camera."""
    Xh = np.concatenate([X, np.ones(X.shape[:-1] + (1,))], axis=-1)
    x = Xh @ P.T
    with np.errstate(invalid="ignore", divide="ignore"):
        out = x[..., :2] / x[..., 2:3]
    return out


def rectify_pair(cam1: PseudoCamera, cam2: PseudoCamera, *, probe_height_m: float = 2000.0
                 ) -> RectifiedPair:
    """Algorithms 2 and 3 for two pseudo-cameras of the same pseudo-image size.

    ``probe_height_m`` is a layer height used only to test the traversal directions of the
    epipolar lines (the vertical flip of the module docstring).
    """
    if cam1.shape != cam2.shape:
        raise BadInputError("rectification", f"pseudo-image sizes differ: {cam1.shape} and "
                            f"{cam2.shape}")
    m, n = cam1.shape
    centre = ((n - 1) / 2.0, (m - 1) / 2.0)
    P1, P2 = cam1.P, cam2.P
    C1 = np.r_[cam1.center_enu_m, 1.0]
    C2 = np.r_[cam2.center_enu_m, 1.0]
    if np.allclose(C1[:3], C2[:3]):
        raise BadInputError("rectification", "the two cameras stand at the same place "
                            "(zero baseline)")
    H1 = column_rectification(P1 @ C2, centre)
    H2 = column_rectification(P2 @ C1, centre)
    # ordering: points along a layer must run the same way down the columns of both images
    P1h, P2h = H1 @ P1, H2 @ P2
    flipped = False
    d = _directions(cam1, H1, np.full(2, centre[0]), centre[1] + np.array([-5.0, 5.0]))
    e, nn = layer_intersection(cam1.center_enu_m, *angles_from_directions(d), probe_height_m)
    pts = np.c_[e, nn, np.full(2, probe_height_m)]
    y1 = _project(P1h, pts)[:, 1]
    y2 = _project(P2h, pts)[:, 1]
    if np.all(np.isfinite(y2)) and (y2[1] - y2[0]) * (y1[1] - y1[0]) < 0:
        flip = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, m - 1.0], [0.0, 0.0, 1.0]])
        H2 = flip @ H2
        P2h = H2 @ P2
        flipped = True
    F = fundamental_matrix(P1h, P2h)
    lines_in_2 = cam1.view.zenith_deg <= cam2.view.zenith_deg
    Hs = rescale_columns(F, n, m, lines_in_image2=lines_in_2)
    if lines_in_2:
        H2 = Hs @ H2
    else:
        H1 = Hs @ H1
    P1h, P2h = H1 @ P1, H2 @ P2
    return RectifiedPair(cam1, cam2, H1, H2, P1h, P2h, fundamental_matrix(P1h, P2h), flipped)


def _directions(cam: PseudoCamera, H: np.ndarray, x_px, y_px) -> np.ndarray:
    x = np.stack(np.broadcast_arrays(np.asarray(x_px, float), np.asarray(y_px, float), 1.0),
                 axis=-1)
    v = x @ (np.linalg.inv(cam.K) @ np.linalg.inv(H)).T  # pseudo-camera frame
    with np.errstate(invalid="ignore", divide="ignore"):
        v = v * np.sign(v[..., 2:3])
        v = np.where(np.abs(v[..., 2:3]) > 1e-9, v, np.nan)
        d = v @ cam.R  # R^T applied to row vectors
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


def pixel_directions(pair: RectifiedPair, which: int, x_px, y_px) -> np.ndarray:
    """Unit ENU directions (..., 3) of rectified pixels (Algorithm 4 step 2).

    ``X = R^T K^-1 H^-1 x`` with the sign that puts the ray in front of the (unrectified)
    pseudo-camera; directions on the line at infinity of the rectifying transform are NaN.
    """
    cam, H = (pair.cam1, pair.H1) if which == 1 else (pair.cam2, pair.H2)
    return _directions(cam, H, x_px, y_px)


@dataclass(frozen=True)
class SamplingMap:
    """Where the pixels of a rectified pseudo-image sample a fisheye image (Algorithm 4 steps
    2-3): ``x``, ``y`` (M, N) float32 fisheye pixel coordinates for ``cv2.remap`` (-10 outside)
    and ``ok`` (M, N) bool, the rays below ``max_zenith_deg`` that the camera model maps. It
    depends on the rectified pair and the camera model only, never on the image, so one map
    serves the image, its cloud raster and every later image of the same geometry."""

    x: np.ndarray
    y: np.ndarray
    ok: np.ndarray
    image_size: tuple[int, int]


def sampling_map(model: CameraModel, pair: RectifiedPair, which: int, *,
                 max_zenith_deg: float = 89.0) -> SamplingMap:
    """The :class:`SamplingMap` of camera ``which`` (1 or 2) of ``pair`` through ``model``."""
    m, n = pair.shape
    yy, xx = np.mgrid[0:m, 0:n].astype(float)
    d = pixel_directions(pair, which, xx, yy)
    zen, az = angles_from_directions(d)
    ok_dir = np.isfinite(zen) & (zen < max_zenith_deg)
    mx, my = model.project(np.where(ok_dir, zen, 0.0), np.where(ok_dir, az, 0.0))
    ok_dir &= np.isfinite(mx) & np.isfinite(my)
    mx = np.where(ok_dir, mx, -10.0).astype(np.float32)
    my = np.where(ok_dir, my, -10.0).astype(np.float32)
    return SamplingMap(mx, my, ok_dir, tuple(int(v) for v in model.image_size))


def pseudo_image(image: np.ndarray, model: CameraModel, pair: RectifiedPair, which: int, *,
                 valid: np.ndarray | None = None, nearest: bool = False,
                 max_zenith_deg: float = 89.0, sampling: SamplingMap | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 4: the rectified pseudo-image of a fisheye image.

    Parameters
    ----------
    image : ndarray (H, W) or (H, W, C)
        Fisheye image (any float or integer type; NaN marks missing pixels of float images).
    model : CameraModel
        Calibrated camera model of that image (``image_size == (W, H)``).
    pair, which : the rectified pair and 1 or 2.
    valid : ndarray (H, W) bool, optional
        Usable pixels of the fisheye image (default: finite values).
    nearest : bool
        Nearest-neighbour instead of bilinear sampling (for class rasters).
    max_zenith_deg : float
        Rays at larger zenith angles are invalid (below the horizon at 90).
    sampling : SamplingMap, optional
        The map of :func:`sampling_map` for this pair, camera and ``max_zenith_deg``, computed
        once and reused (default: computed here).

    Returns
    -------
    sampled : ndarray (M, N) or (M, N, C), float32 (NaN where invalid) or the input dtype when
        ``nearest`` (0 where invalid).
    valid : ndarray (M, N) bool
    """
    import cv2

    h, w = image.shape[:2]
    if model.image_size != (w, h):
        raise BadInputError("pseudo-image", f"image {w}x{h} px does not match the camera model's "
                            f"image_size {model.image_size[0]}x{model.image_size[1]}")
    if sampling is None:
        sampling = sampling_map(model, pair, which, max_zenith_deg=max_zenith_deg)
    elif sampling.image_size != (w, h) or sampling.x.shape != pair.shape:
        raise BadInputError("pseudo-image", "the sampling map was made for another image size "
                            "or pseudo-image")
    mx, my, ok_dir = sampling.x, sampling.y, sampling.ok
    if valid is None:
        if np.issubdtype(image.dtype, np.floating):
            fin = np.isfinite(image)
            valid = fin.all(axis=-1) if image.ndim == 3 else fin
        else:
            valid = np.ones((h, w), bool)
    vmap = cv2.remap(valid.astype(np.uint8), mx, my, cv2.INTER_NEAREST,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    if nearest:
        out = cv2.remap(np.ascontiguousarray(image), mx, my, cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        ok = vmap & ok_dir
        return out, ok
    src = np.nan_to_num(np.asarray(image, dtype=np.float32), nan=0.0)
    if not valid.all():
        src = src.copy()
        src[~valid] = 0.0
    out = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=0)
    # bilinear samples touching an invalid fisheye pixel are invalid
    vlin = cv2.remap(valid.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ok = ok_dir & vmap & (vlin > 0.999)
    out = np.where(ok[..., None] if out.ndim == 3 else ok, out, np.nan).astype(np.float32)
    return out, ok


def disparity_band(pair: RectifiedPair, height_range_m: tuple[float, float], *,
                   max_zenith_deg: float = 89.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of image 2 where each pixel of image 1 can match for heights in the range.

    For every rectified pixel (row i, column c) of image 1, its ray from camera 1 meets the
    layers at the lowest and highest height (:func:`skycast.geometry.rays.layer_intersection`);
    the two points project onto rows ``j`` of image 2 in the same column (epipolar geometry).

    Returns
    -------
    k_lo, k_hi : ndarray (M, N) int32
        Smallest and largest shift ``k = j - i`` [px] (``k_lo > k_hi`` where the ray cannot meet
        the range, e.g. below the horizon).
    k_mid : ndarray (M, N) float64
        Shift at the nominal (geometric-mean) height, NaN where undefined.
    """
    lo, hi = (float(v) for v in height_range_m)
    m, n = pair.shape
    yy, xx = np.mgrid[0:m, 0:n].astype(float)
    d = pixel_directions(pair, 1, xx, yy)
    zen, az = angles_from_directions(d)
    c1 = pair.cam1.center_enu_m
    ks = []
    for h in (lo, hi, float(np.sqrt(lo * hi))):
        e, nn = layer_intersection(c1, zen, az, h, max_zenith_deg=max_zenith_deg)
        pts = np.stack([e, nn, np.full_like(e, h)], axis=-1)
        y2 = _project(pair.P2, pts)[..., 1]
        ks.append(y2 - yy)
    a, b, mid = ks
    k_lo = np.floor(np.fmin(a, b) - 1.0)
    k_hi = np.ceil(np.fmax(a, b) + 1.0)
    bad = ~(np.isfinite(a) & np.isfinite(b))
    k_lo = np.where(bad, 1, np.clip(k_lo, -m, m)).astype(np.int32)
    k_hi = np.where(bad, 0, np.clip(k_hi, -m, m)).astype(np.int32)
    return k_lo, k_hi, mid
