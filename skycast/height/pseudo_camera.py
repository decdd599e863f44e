"""Perspective pseudo-cameras for fisheye stereo (seed sections 5.3.1-5.3.3).

A pseudo-camera is an ideal perspective camera standing where a sky camera stands; its image (a
*pseudo-image*) is sampled from the calibrated fisheye image (:mod:`skycast.height.rectify`,
Algorithm 4), so that epipolar lines become straight and matching can run along image columns.

- :func:`view_rotation`: the world (ENU) -> pseudo-camera rotation of eq. 5.2 for a view
  direction (zenith, azimuth): ``R^T = [e_x e_y n]``.
- :func:`corner_points`: the four corners of the field of view on the plane ``z_cam = 1``
  (eqs. 5.4a-d), optionally offset from the optical axis (an off-axis window, see below).
- :func:`dlt_homography`: the normalised Direct Linear Transform (Hartley 1997) used for ``K``
  (eq. 5.9) and for the rescaling ``H_s`` of Algorithm 3.
- :func:`pseudo_camera`: ``K`` from the corners by DLT (eqs. 5.8-5.9) and
  ``P = K R [I | -C]`` (eq. 5.6).
- :func:`auto_views`: the automatic choice of view direction and field of view that the seed
  leaves to future work (section 5.3.3, "must be set appropriately for each camera").

Pixel conventions: 0-based pixel centres, ``x`` = column and ``y`` = row; the corners of
eq. 5.8 are ``(0, 0), (N-1, 0), (N-1, M-1), (0, M-1)`` (the seed counts from 1). As in eq. 5.4
the top-left corner is at camera ``(-tan, +tan)``, so ``K`` has a negative ``y`` scale: with the
basis of eq. 5.2 a pseudo-image is the sky seen from below, not mirrored.

The automatic choice
--------------------
Both pseudo-cameras get the *same* orientation: view zenith 0 (image planes horizontal) and view
azimuth along the baseline. The image planes are then parallel to each other and to the
baseline, so the epipoles lie at infinity along the image ``y`` axis and Algorithm 2 reduces to
the identity: no projective warp. A horizontal cloud layer is parallel to both image planes, so
its two pseudo-images differ by a pure shift along the columns (disparity ``f b / h``): the
41 x 41 matching windows of section 5.3.6 see the same texture at the same scale in both images,
which removes the "dissimilarity in perspective" that section 5.4.1 names as the main cause of
false matches (case cumulus-06). Each camera's window is centred off-axis on the middle of the
common sky, the part of a layer at the nominal height (geometric mean of the search range) that
both cameras see within ``max_zenith_deg``; the window covers that lens-shaped region. The
seed's own verged set-up (a view zenith and azimuth per camera, symmetric field of view) is
available by building the views explicitly (:class:`PseudoView`).

References
----------
Urquhart, B. (2014), sections 5.3.1-5.3.3, eqs. 5.1-5.9.
Hartley, R. I. (1997). In defense of the eight-point algorithm. IEEE TPAMI 19(6), 580-593.
doi:10.1109/34.601246
Hartley, R., Zisserman, A. (2004). Multiple View Geometry in Computer Vision, 2nd ed.
Cambridge University Press. doi:10.1017/CBO9780511811685
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.errors import BadInputError, ConfigError

__all__ = [
    "PseudoView",
    "PseudoCamera",
    "view_rotation",
    "corner_points",
    "dlt_homography",
    "calibration_matrix",
    "pseudo_camera",
    "camera_matrix",
    "auto_views",
    "common_sky",
]


@dataclass(frozen=True)
class PseudoView:
    """Where a pseudo-camera looks and how its image is sampled.

    Parameters
    ----------
    zenith_deg, azimuth_deg : float
        View direction (theta, phi) of eq. 5.2 [deg]; azimuth clockwise from north.
    fov_h_deg, fov_v_deg : float
        Horizontal and vertical field of view (psi_h, psi_v of eq. 5.4) [deg], < 180.
    width_px, height_px : int
        Pseudo-image size N (columns) and M (rows), eq. 5.8.
    offset : (float, float)
        Centre of the window on the plane ``z_cam = 1`` (``(0, 0)``: the seed's symmetric
        window about the view direction) [tan units].
    """

    zenith_deg: float
    azimuth_deg: float
    fov_h_deg: float
    fov_v_deg: float
    width_px: int
    height_px: int
    offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("fov_h_deg", "fov_v_deg"):
            v = float(getattr(self, name))
            if not 0.0 < v < 179.0:
                raise ConfigError(f"{name}: {v} outside (0, 179) deg")
        if int(self.width_px) < 8 or int(self.height_px) < 8:
            raise ConfigError(f"pseudo-image size {self.width_px}x{self.height_px} below 8 px")
        if not 0.0 <= float(self.zenith_deg) < 90.0:
            raise ConfigError(f"zenith_deg: {self.zenith_deg} outside [0, 90)")
        object.__setattr__(self, "width_px", int(self.width_px))
        object.__setattr__(self, "height_px", int(self.height_px))
        object.__setattr__(self, "offset", (float(self.offset[0]), float(self.offset[1])))

    def to_dict(self) -> dict:
        return {"zenith_deg": float(self.zenith_deg), "azimuth_deg": float(self.azimuth_deg),
                "fov_h_deg": float(self.fov_h_deg), "fov_v_deg": float(self.fov_v_deg),
                "width_px": self.width_px, "height_px": self.height_px,
                "offset": list(self.offset)}


def view_rotation(zenith_deg: float, azimuth_deg: float) -> np.ndarray:
    """World (ENU) -> pseudo-camera rotation R (3, 3) of eq. 5.2.

    ``n = (sin t sin p, sin t cos p, cos t)``, ``e_x = (-cos p, sin p, 0)``,
    ``e_y = (-cos t sin p, -cos t cos p, sin t)``, ``R^T = [e_x e_y n]`` (right-handed:
    ``e_x x e_y = n``).
    """
    t = np.radians(float(zenith_deg))
    p = np.radians(float(azimuth_deg))
    n = np.array([np.sin(t) * np.sin(p), np.sin(t) * np.cos(p), np.cos(t)])
    ex = np.array([-np.cos(p), np.sin(p), 0.0])
    ey = np.array([-np.cos(t) * np.sin(p), -np.cos(t) * np.cos(p), np.sin(t)])
    return np.stack([ex, ey, n])


def corner_points(fov_h_deg: float, fov_v_deg: float,
                  offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Corners of the field of view on ``z_cam = 1`` (eqs. 5.4a-d), (4, 3).

    Order: top-left, top-right, bottom-right, bottom-left (``x`` right, ``y`` up on the plane,
    as in eq. 5.4); ``offset`` shifts the window centre off the optical axis.
    """
    th = np.tan(np.radians(fov_h_deg) / 2.0)
    tv = np.tan(np.radians(fov_v_deg) / 2.0)
    ox, oy = offset
    return np.array([[ox - th, oy + tv, 1.0], [ox + th, oy + tv, 1.0],
                     [ox + th, oy - tv, 1.0], [ox - th, oy - tv, 1.0]])


def _normaliser(p: np.ndarray) -> np.ndarray:
    """Hartley (1997) similarity: centroid to the origin, mean distance sqrt(2)."""
    c = p.mean(axis=0)
    d = np.sqrt(((p - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def dlt_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Homography H (3, 3) with ``dst ~ H src`` by the normalised DLT (Hartley 1997).

    Parameters
    ----------
    src, dst : ndarray (n, 2), n >= 4
        Inhomogeneous points (any units).

    Returns
    -------
    ndarray (3, 3), scaled so that ``H[2, 2] = 1`` when it is not zero.

    Notes
    -----
    Each pair gives the two rows of ``[x_i^T]^perp^T H X_i = 0`` (eq. 5.9 after the vec
    operator); the solution is the right singular vector of the smallest singular value.
    """
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2 or src.shape[0] < 4:
        raise BadInputError("dlt_homography", f"need (n >= 4, 2) point pairs, got {src.shape} "
                            f"and {dst.shape}")
    ts, td = _normaliser(src), _normaliser(dst)
    s = np.c_[src, np.ones(len(src))] @ ts.T
    d = np.c_[dst, np.ones(len(dst))] @ td.T
    rows = []
    for (x, y, w), (u, v, q) in zip(s, d, strict=True):
        rows.append([0, 0, 0, -q * x, -q * y, -q * w, v * x, v * y, v * w])
        rows.append([q * x, q * y, q * w, 0, 0, 0, -u * x, -u * y, -u * w])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    hn = vt[-1].reshape(3, 3)
    h = np.linalg.inv(td) @ hn @ ts
    return h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h


def pixel_corners(width_px: int, height_px: int) -> np.ndarray:
    """Pixel corners of eq. 5.8 (0-based): (0, 0), (N-1, 0), (N-1, M-1), (0, M-1); (4, 2)."""
    n, m = width_px - 1.0, height_px - 1.0
    return np.array([[0.0, 0.0], [n, 0.0], [n, m], [0.0, m]])


def calibration_matrix(view: PseudoView) -> np.ndarray:
    """K (3, 3) mapping the corners of eq. 5.4 onto the pixel corners of eq. 5.8 (DLT, eq. 5.9)."""
    cam = corner_points(view.fov_h_deg, view.fov_v_deg, view.offset)
    return dlt_homography(cam[:, :2], pixel_corners(view.width_px, view.height_px))


def camera_matrix(K: np.ndarray, R: np.ndarray, center_enu_m) -> np.ndarray:
    """P = K R [I | -C] (eq. 5.6), (3, 4)."""
    C = np.asarray(center_enu_m, dtype=float).reshape(3)
    return np.asarray(K, float) @ np.asarray(R, float) @ np.c_[np.eye(3), -C]


@dataclass(frozen=True)
class PseudoCamera:
    """A pseudo-camera: view, rotation R (eq. 5.2), calibration K (eq. 5.9), centre C [m ENU]."""

    view: PseudoView
    R: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    center_enu_m: np.ndarray = field(repr=False)

    @property
    def P(self) -> np.ndarray:
        """Perspective projection matrix (3, 4) of eq. 5.6."""
        return camera_matrix(self.K, self.R, self.center_enu_m)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows M, columns N) of the pseudo-image."""
        return self.view.height_px, self.view.width_px


def pseudo_camera(view: PseudoView, center_enu_m) -> PseudoCamera:
    """The pseudo-camera of ``view`` standing at ``center_enu_m`` (section 5.3.3)."""
    return PseudoCamera(view, view_rotation(view.zenith_deg, view.azimuth_deg),
                        calibration_matrix(view), np.asarray(center_enu_m, float).reshape(3))


# ---------------------------------------------------------------------------- automatic choice
@dataclass(frozen=True)
class CommonSky:
    """The part of a layer at ``height_m`` that two cameras both see within a zenith limit.

    Attributes
    ----------
    height_m : float
        Layer height [m, ENU up].
    center_en_m : (2,) east, north of the middle of the common region [m].
    half_along_m, half_across_m : float
        Half extents of the lens-shaped region along and across the baseline [m].
    baseline_azimuth_deg : float
        Azimuth of the horizontal baseline from camera 1 to camera 2 [deg].
    """

    height_m: float
    center_en_m: np.ndarray
    half_along_m: float
    half_across_m: float
    baseline_azimuth_deg: float


def common_sky(pos1_enu_m, pos2_enu_m, height_m: float, *, max_zenith_deg: float = 70.0,
               source: str = "camera pair") -> CommonSky:
    """The common sky of two cameras on a layer (discs of radius ``dh tan(max_zenith)``).

    Raises
    ------
    BadInputError
        When the discs do not overlap (the cameras see no common sky), naming ``source``.
    """
    c1 = np.asarray(pos1_enu_m, float).reshape(3)
    c2 = np.asarray(pos2_enu_m, float).reshape(3)
    tz = np.tan(np.radians(max_zenith_deg))
    r1 = (height_m - c1[2]) * tz
    r2 = (height_m - c2[2]) * tz
    d = c2[:2] - c1[:2]
    b = float(np.hypot(*d))
    if r1 <= 0 or r2 <= 0 or b >= r1 + r2:
        raise BadInputError(source, f"the cameras see no common sky: baseline {b:.0f} m, sky "
                            f"radius {max(r1, 0):.0f} m / {max(r2, 0):.0f} m at {height_m:.0f} m "
                            f"within {max_zenith_deg:g} deg zenith")
    if b < 1e-6:
        return CommonSky(height_m, c1[:2].copy(), min(r1, r2), min(r1, r2), 0.0)
    u = d / b
    # lens between the discs along the baseline: from b - r2 to r1 (from camera 1)
    a0, a1 = max(-r1, b - r2), min(r1, b + r2)
    xm = 0.5 * (a0 + a1)
    # width across: at the chord where the two circles meet (or the smaller disc)
    xc = (b * b + r1 * r1 - r2 * r2) / (2.0 * b)
    half_across = np.sqrt(max(r1 * r1 - xc * xc, 0.0)) if a0 < xc < a1 else min(r1, r2)
    if b + min(r1, r2) <= max(r1, r2):  # one disc inside the other
        half_across = min(r1, r2)
    az = float(np.degrees(np.arctan2(u[0], u[1])) % 360.0)
    return CommonSky(height_m, c1[:2] + xm * u, 0.5 * (a1 - a0), float(half_across), az)


def auto_views(pos1_enu_m, pos2_enu_m, *, height_range_m: tuple[float, float],
               max_zenith_deg: float = 70.0, max_size_px: int = 512, min_size_px: int = 256,
               pixel_angle_deg: float | None = None, nominal_height_m: float | None = None,
               preferred_zenith_deg: float = 60.0, min_half_tan: float = 0.5,
               source: str = "camera pair") -> tuple[PseudoView, PseudoView]:
    """Automatic view direction and field of view of both pseudo-cameras (module docstring).

    Parameters
    ----------
    pos1_enu_m, pos2_enu_m : (3,) camera positions [m ENU].
    height_range_m : (low, high)
        Search range of cloud heights [m ENU up]; the nominal height is its geometric mean.
    max_zenith_deg : float
        Largest zenith angle at which either camera is asked to see the common sky [deg].
    preferred_zenith_deg, min_half_tan : float
        The windows cover the common sky within the smallest zenith limit between
        ``preferred_zenith_deg`` and ``max_zenith_deg`` at which the common sky reaches
        ``min_half_tan`` (tan units, 0.5: about 27 deg of view) on each side of its middle
        along the baseline. Near the horizon a horizontal pseudo-image samples the fisheye
        ever more sparsely (a pseudo-pixel at 70 deg spans 0.12 of the radial angle of one at
        the zenith), and matching errors grow with it (twin: 0.4 % median height error below
        20 deg, 5 % at 65-75 deg, 250 m baseline under cloud at 2 km), so the window only
        reaches far toward the horizon when the geometry needs it (wide baselines under low
        cloud).
    max_size_px, min_size_px : int
        Bounds of the longest side of the pseudo-images [px].
    pixel_angle_deg : float, optional
        Angular size of a pseudo-pixel at the window centre [deg] (e.g. the fisheye's pixel
        there), within the size bounds; None: the longest side is ``max_size_px``.
    nominal_height_m : float, optional
        Height whose common sky the windows cover [m]; None: the geometric mean of the range.

    Returns
    -------
    (PseudoView, PseudoView)
        Same orientation (zenith 0, azimuth along the baseline) and field of view; each window
        centred on the middle of the common sky at the nominal height.
    """
    lo, hi = (float(v) for v in height_range_m)
    if not 0 < lo < hi:
        raise ConfigError(f"height_range_m: expected 0 < low < high, got {height_range_m}")
    c1 = np.asarray(pos1_enu_m, float).reshape(3)
    c2 = np.asarray(pos2_enu_m, float).reshape(3)
    h0 = float(np.sqrt(lo * hi)) if nominal_height_m is None else float(nominal_height_m)
    sky = common_sky(c1, c2, h0, max_zenith_deg=max_zenith_deg, source=source)
    dh_min = h0 - max(c1[2], c2[2])
    z = min(preferred_zenith_deg, max_zenith_deg)
    while z < max_zenith_deg:
        try:
            s_z = common_sky(c1, c2, h0, max_zenith_deg=z, source=source)
            if s_z.half_along_m >= min_half_tan * dh_min:
                sky = s_z
                break
        except BadInputError:
            pass
        z = min(max_zenith_deg, z + 1.0)
    az = sky.baseline_azimuth_deg
    R = view_rotation(0.0, az)
    views = []
    # window half sizes in tan units; columns (x) across the baseline, rows (y) along it
    dh1 = h0 - c1[2]
    tan_x = sky.half_across_m / dh1
    tan_y = sky.half_along_m / dh1
    if pixel_angle_deg is not None:
        centre_dir = np.r_[sky.center_en_m - c1[:2], dh1]
        cz = centre_dir[2] / np.linalg.norm(centre_dir)
        f = cz * cz / np.radians(pixel_angle_deg)  # radial pseudo-pixel = pixel_angle at centre
        longest = float(np.clip(2.0 * f * max(tan_x, tan_y), min_size_px, max_size_px))
        f = longest / (2.0 * max(tan_x, tan_y))
    else:
        f = max_size_px / (2.0 * max(tan_x, tan_y))
    n = max(16, int(round(2.0 * f * tan_x)))
    m = max(16, int(round(2.0 * f * tan_y)))
    fov_h = float(np.degrees(2.0 * np.arctan(tan_x)))
    fov_v = float(np.degrees(2.0 * np.arctan(tan_y)))
    for c in (c1, c2):
        dh = h0 - c[2]
        v = R @ np.r_[sky.center_en_m - c[:2], dh]
        # the same window size on the layer from both cameras (heights differ by dh)
        s = dh1 / dh
        fh = float(np.degrees(2.0 * np.arctan(tan_x * s)))
        fv = float(np.degrees(2.0 * np.arctan(tan_y * s)))
        views.append(PseudoView(0.0, az, fh if c is c2 else fov_h, fv if c is c2 else fov_v,
                                n, m, (v[0] / v[2], v[1] / v[2])))
    return views[0], views[1]
