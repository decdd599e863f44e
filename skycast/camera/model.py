"""General central camera model of a fisheye sky camera (seed section 3.3).

Forward model (section 3.3.1): a world direction (zenith, azimuth) is rotated into the camera
frame (Euclidean transform, eq. 3.3; the translation is zero for directions to the sky), turned
into the ray angles (theta, phi) of eq. 3.5, mapped onto the calibrated image plane by one of the
lens projections of eq. 3.8a-e plus a residual radial polynomial (eq. 3.9, N = 9) and the
Brown-Conrady decentering terms of eq. 3.12 (p1..p4), and converted to pixels by the affine
camera matrix K of eq. 3.4.

Backward model (section 3.3.2): the separate backward model of eqs. 3.13-3.17 (coefficients
``b`` and ``q``) is fitted to synthetic points from the forward model covering the whole image
circle (section 3.5.3, :meth:`CameraModel.with_backward_fit`). :meth:`CameraModel.backproject`
uses it as the starting point of a few Newton iterations on the forward model, so that
``project(backproject(x)) == x`` to far better than 0.01 px; ``refine=False`` gives the seed's
pure backward model.

Frames and parameter meanings (also the JSON contract of ``skycast calibrate-track``):

- World frame: east-north-up (ENU); azimuth clockwise from north; zenith from the vertical.
- Camera frame: ``x`` along increasing image column, ``y`` along increasing row, ``z`` the optical
  axis toward the sky. Pixel ``x`` = column, ``y`` = row, pixel centres at integers.
- ``alpha_x_px``, ``alpha_y_px``, ``skew``, ``x0_px``, ``y0_px``: the entries of K (eq. 3.4).
- ``tilt_deg``: angle between the optical axis and the zenith; ``tilt_azimuth_deg``: azimuth
  toward which the optical axis leans; ``rotation_deg``: azimuth of the camera's +x axis
  projected on the horizontal. A plain (non-mirrored) camera has a right-handed camera frame;
  ``mirrored=True`` (a dome-mirror imager) flips the camera ``y`` axis.

References
----------
Urquhart, B. (2014). Development of a sky imaging system for short-term solar power forecasting.
PhD dissertation, UC San Diego, chapter 3.
Urquhart, B., Kurtz, B., Kleissl, J. (2016). Sky camera geometric calibration using solar
observations. Atmos. Meas. Tech. 9, 4279-4294. doi:10.5194/amt-9-4279-2016
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from functools import cached_property
from typing import Any

import numpy as np

from skycast.errors import BadInputError, ConfigError
from skycast.geometry.distortion import decentering
from skycast.geometry.projections import g_forward, g_inverse, projection_names
from skycast.geometry.projections import get_method as get_projection
from skycast.geometry.rays import directions
from skycast.geometry.rotations import angles_from_rotation, rotation_from_angles
from skycast.registry import UnknownMethodError

__all__ = ["PROJECTIONS", "CameraModel", "forward_calibrated", "as_model"]

PROJECTIONS = projection_names()
"""Names of the lens projections g_o of eq. 3.8a-e (the registry in skycast.geometry)."""

N_RADIAL = 8  # k2..k9 of eq. 3.9 (N = 9; k1 is absorbed by the focal lengths)
N_DECENTER = 4  # p1..p4 of eq. 3.12
N_BACK_RADIAL = 8  # b2..b9 of eq. 3.15
N_BACK_DECENTER = 5  # q1..q5 of eq. 3.13


def forward_calibrated(theta: np.ndarray, phi: np.ndarray, projection: str, k: np.ndarray,
                       p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 3 of section 3.3.1.3: ray angles (rad) -> calibrated image plane (x_hat, y_hat).

    ``r_hat = g_o(theta) + sum_{n=2}^{9} k_n theta^n`` (eq. 3.9) and the decentering of
    eq. 3.12 with profile ``r_hat^2 + p3 r_hat^4 + p4 r_hat^6``.
    """
    r_hat = g_forward(theta, projection)
    if len(k):
        r_hat = r_hat + np.polynomial.polynomial.polyval(theta, np.r_[0.0, 0.0, k])
    c, s = np.cos(phi), np.sin(phi)
    xh = r_hat * c
    yh = r_hat * s
    if len(p) and np.any(np.asarray(p) != 0):
        dx, dy = decentering(r_hat, c, s, p)
        xh = xh + dx
        yh = yh + dy
    return xh, yh


def _floats(name: str, v: Any, n: int) -> tuple[float, ...]:
    v = tuple(float(x) for x in (v or ()))
    if v and len(v) != n:
        raise ConfigError(f"{name}: expected {n} coefficients or none, got {len(v)}")
    if any(not np.isfinite(x) for x in v):
        raise ConfigError(f"{name}: coefficients must be finite")
    return v


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Forward and backward camera model of seed section 3.3 (see the module docstring).

    Parameters
    ----------
    projection : str
        Nominal lens projection g_o (eq. 3.8a-e): equisolid, equidistant, stereographic,
        orthographic or perspective.
    image_size : (int, int)
        (width, height) of the image [px].
    alpha_x_px, alpha_y_px, skew, x0_px, y0_px : float
        Camera matrix K of eq. 3.4 [px per unit normalised radius; px].
    rotation_deg, tilt_deg, tilt_azimuth_deg : float
        Pose: azimuth of the camera +x axis on the horizontal, tilt of the optical axis from the
        zenith and the azimuth it leans toward [deg].
    mirrored : bool
        Mirror image (left-handed camera frame, e.g. a dome-mirror imager).
    k : tuple of 8 floats or ()
        Residual radial polynomial k2..k9 of eq. 3.9 (theta in rad).
    p : tuple of 4 floats or ()
        Decentering coefficients p1..p4 of eq. 3.12.
    b, q : tuple of 8 / 5 floats or ()
        Backward model coefficients b2..b9 (eq. 3.15) and q1..q5 (eq. 3.13); filled by
        :meth:`with_backward_fit`.
    fov_deg : float
        Largest camera field angle theta [deg] that the model maps (90 for a 180 deg fisheye).
    """

    projection: str
    image_size: tuple[int, int]
    alpha_x_px: float
    alpha_y_px: float
    skew: float
    x0_px: float
    y0_px: float
    rotation_deg: float = 0.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    mirrored: bool = False
    k: tuple[float, ...] = ()
    p: tuple[float, ...] = ()
    b: tuple[float, ...] = ()
    q: tuple[float, ...] = ()
    fov_deg: float = 90.0

    def __post_init__(self) -> None:
        try:
            get_projection(self.projection)
        except UnknownMethodError as exc:
            raise ConfigError(f"projection: {exc}") from None
        size = tuple(int(v) for v in self.image_size)
        if len(size) != 2 or min(size) < 1:
            raise ConfigError(f"image_size: expected (width, height) > 0, got {self.image_size}")
        object.__setattr__(self, "image_size", size)
        for name in ("alpha_x_px", "alpha_y_px", "skew", "x0_px", "y0_px", "rotation_deg",
                     "tilt_deg", "tilt_azimuth_deg", "fov_deg"):
            v = float(getattr(self, name))
            if not np.isfinite(v):
                raise ConfigError(f"{name}: must be finite, got {v}")
            object.__setattr__(self, name, v)
        if self.alpha_x_px <= 0 or self.alpha_y_px <= 0:
            raise ConfigError("alpha_x_px, alpha_y_px: focal lengths must be positive")
        if not 0.0 <= self.tilt_deg < 90.0:
            raise ConfigError(f"tilt_deg: {self.tilt_deg} outside [0, 90)")
        if not 0.0 < self.fov_deg <= 120.0 or (self.projection == "perspective"
                                                and self.fov_deg >= 90.0):
            raise ConfigError(f"fov_deg: {self.fov_deg} not valid for {self.projection}")
        object.__setattr__(self, "mirrored", bool(self.mirrored))
        object.__setattr__(self, "k", _floats("k", self.k, N_RADIAL))
        object.__setattr__(self, "p", _floats("p", self.p, N_DECENTER))
        object.__setattr__(self, "b", _floats("b", self.b, N_BACK_RADIAL))
        object.__setattr__(self, "q", _floats("q", self.q, N_BACK_DECENTER))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def simple(cls, *, projection: str = "equisolid", image_size: tuple[int, int],
               center_xy_px: tuple[float, float], radius_px: float, rotation_deg: float = 0.0,
               tilt_deg: float = 0.0, tilt_azimuth_deg: float = 0.0,
               mirrored: bool = False) -> CameraModel:
        """An ideal lens: square pixels, no distortion; the 90 deg ring has ``radius_px``.

        ``center_xy_px`` is (x0, y0) = (column, row) of the principal point; the focal length is
        ``radius_px / g_o(90 deg)`` (eq. 3.20).
        """
        if projection == "perspective":
            raise ConfigError("projection: 'perspective' cannot image the 90 deg ring; use the "
                              "full constructor with fov_deg < 90")
        alpha = float(radius_px) / float(g_forward(np.pi / 2, projection))
        return cls(projection=projection, image_size=tuple(image_size), alpha_x_px=alpha,
                   alpha_y_px=alpha, skew=0.0, x0_px=float(center_xy_px[0]),
                   y0_px=float(center_xy_px[1]), rotation_deg=rotation_deg, tilt_deg=tilt_deg,
                   tilt_azimuth_deg=tilt_azimuth_deg, mirrored=mirrored)

    @classmethod
    def from_matrix(cls, R: np.ndarray, **kwargs: Any) -> CameraModel:
        """Build from a world->camera rotation matrix instead of the pose angles."""
        rot, tilt, taz, mir = angles_from_rotation(R)
        return cls(rotation_deg=rot, tilt_deg=tilt, tilt_azimuth_deg=taz, mirrored=mir, **kwargs)

    def replace(self, **changes: Any) -> CameraModel:
        """A copy with some fields changed (the backward fit is dropped unless given)."""
        if not ({"b", "q"} & changes.keys()):
            changes.setdefault("b", ())
            changes.setdefault("q", ())
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe mapping of every field (lists for tuples)."""
        d = dataclasses.asdict(self)
        for key in ("image_size", "k", "p", "b", "q"):
            d[key] = list(d[key])
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CameraModel:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError."""
        names = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(d) - names)
        if extra:
            raise ConfigError(f"camera model: unknown keys {extra}")
        missing = sorted(f.name for f in dataclasses.fields(cls)
                         if f.default is dataclasses.MISSING and f.name not in d)
        if missing:
            raise ConfigError(f"camera model: missing keys {missing}")
        kw = dict(d)
        for key in ("image_size", "k", "p", "b", "q"):
            if key in kw:
                kw[key] = tuple(kw[key])
        return cls(**kw)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    # ------------------------------------------------------------------ geometry
    @cached_property
    def R(self) -> np.ndarray:
        """World (ENU) -> camera rotation (3, 3), rows = camera axes in ENU (eq. 3.3)."""
        return rotation_from_angles(self.rotation_deg, self.tilt_deg, self.tilt_azimuth_deg,
                                    self.mirrored)

    @property
    def K(self) -> np.ndarray:
        """Affine camera matrix of eq. 3.4."""
        return np.array([[self.alpha_x_px, self.skew, self.x0_px],
                         [0.0, self.alpha_y_px, self.y0_px], [0.0, 0.0, 1.0]])

    @property
    def k_array(self) -> np.ndarray:
        return np.asarray(self.k or np.zeros(N_RADIAL))

    @property
    def p_array(self) -> np.ndarray:
        return np.asarray(self.p or np.zeros(N_DECENTER))

    def radial(self, theta_rad: np.ndarray) -> np.ndarray:
        """Normalised radius r_hat(theta) of eq. 3.9."""
        theta_rad = np.asarray(theta_rad, dtype=float)
        return g_forward(theta_rad, self.projection) + np.polynomial.polynomial.polyval(
            theta_rad, np.r_[0.0, 0.0, self.k_array])

    def _cam_to_pixel(self, xh: np.ndarray, yh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (self.alpha_x_px * xh + self.skew * yh + self.x0_px,
                self.alpha_y_px * yh + self.y0_px)

    def _pixel_to_cam(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        yh = (np.asarray(y, float) - self.y0_px) / self.alpha_y_px
        xh = (np.asarray(x, float) - self.x0_px - self.skew * yh) / self.alpha_x_px
        return xh, yh

    def camera_angles(self, zenith_deg: np.ndarray, azimuth_deg: np.ndarray):
        """Camera-frame ray angles (theta, phi) [rad] of world directions (eq. 3.5)."""
        d = directions(zenith_deg, azimuth_deg)
        xc = d @ self.R.T
        theta = np.arctan2(np.hypot(xc[..., 0], xc[..., 1]), xc[..., 2])
        phi = np.arctan2(xc[..., 1], xc[..., 0])
        return theta, phi

    def project(self, zenith_deg: np.ndarray, azimuth_deg: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Forward model (section 3.3.1.3): world direction -> pixel (x = column, y = row).

        Parameters
        ----------
        zenith_deg, azimuth_deg : array_like, same shape
            Directions [deg]; azimuth clockwise from north.

        Returns
        -------
        x_px, y_px : ndarray
            Pixel coordinates; NaN where the camera field angle exceeds ``fov_deg``.
        """
        zenith_deg = np.asarray(zenith_deg, dtype=float)
        azimuth_deg = np.asarray(azimuth_deg, dtype=float)
        theta, phi = self.camera_angles(zenith_deg, azimuth_deg)
        xh, yh = forward_calibrated(theta, phi, self.projection, self.k_array, self.p_array)
        x, y = self._cam_to_pixel(xh, yh)
        bad = ~(theta <= np.radians(self.fov_deg) + 1e-7)
        x = np.where(bad, np.nan, x)
        y = np.where(bad, np.nan, y)
        return x, y

    def _forward_v(self, vx: np.ndarray, vy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated image point of the ray v = theta (cos phi, sin phi)."""
        theta = np.hypot(vx, vy)
        phi = np.arctan2(vy, vx)
        return forward_calibrated(theta, phi, self.projection, self.k_array, self.p_array)

    def _backward_initial(self, xh: np.ndarray, yh: np.ndarray):
        """Seed backward model (eqs. 3.13-3.17): calibrated point -> (theta, phi) [rad]."""
        r = np.hypot(xh, yh)
        if self.q:
            with np.errstate(invalid="ignore", divide="ignore"):
                c = np.where(r > 0, xh / r, 1.0)
                s = np.where(r > 0, yh / r, 0.0)
            dx, dy = decentering(r, c, s, self.q)
            ux, uy = xh - dx, yh - dy
        else:
            ux, uy = xh, yh
        r_hat = np.hypot(ux, uy)
        g = r_hat
        if self.b:
            g = r_hat - np.polynomial.polynomial.polyval(r, np.r_[0.0, 0.0, np.asarray(self.b)])
        elif any(self.k):
            # No backward fit yet: invert r_hat(theta) by interpolation on a fine grid.
            th = np.linspace(0.0, np.radians(self.fov_deg) * 1.05, 4001)
            rr = self.radial(th)
            inc = np.diff(rr) > 0
            last = int(np.argmin(inc)) if not inc.all() else inc.size
            if last > 10:  # the monotone part of r_hat(theta)
                th, rr = th[: last + 1], rr[: last + 1]
                t0 = np.interp(r_hat, rr, th)
                return np.where(r_hat <= rr[-1] * 1.02, t0, np.nan), np.arctan2(uy, ux)
        return g_inverse(g, self.projection), np.arctan2(uy, ux)

    def backproject(self, x_px: np.ndarray, y_px: np.ndarray, *, refine: bool = True,
                    max_iter: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """Backward model (section 3.3.2): pixel -> world direction (zenith, azimuth) [deg].

        Parameters
        ----------
        x_px, y_px : array_like
            Pixel column and row.
        refine : bool
            Polish the seed's backward model (eqs. 3.13-3.17) with Newton iterations on the
            forward model, so that :meth:`project` returns the input pixel (to ~1e-6 px).
        max_iter : int
            Largest number of Newton iterations.

        Returns
        -------
        zenith_deg, azimuth_deg : ndarray
            NaN for pixels outside the field of view (camera field angle above ``fov_deg``).
        """
        x_px = np.asarray(x_px, dtype=float)
        y_px = np.asarray(y_px, dtype=float)
        xh, yh = self._pixel_to_cam(x_px, y_px)
        theta, phi = self._backward_initial(xh, yh)
        distorted = any(self.k) or any(self.p)
        if refine and distorted:
            theta, phi = self._newton(xh, yh, theta, phi, max_iter)
        theta_max = np.radians(self.fov_deg)
        ok = np.isfinite(theta) & (theta <= theta_max + 1e-7)
        theta = np.where(ok, np.minimum(theta, theta_max), np.nan)
        c = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)],
                     axis=-1)
        w = c @ self.R  # R^T applied to row vectors (eq. 3.18 with t = 0)
        zen = np.degrees(np.arccos(np.clip(w[..., 2], -1.0, 1.0)))
        az = np.degrees(np.arctan2(w[..., 0], w[..., 1])) % 360.0
        return np.where(ok, zen, np.nan), np.where(ok, az, np.nan)

    def _newton(self, xh, yh, theta, phi, max_iter):
        """Newton iterations on v = theta (cos phi, sin phi) solving forward(v) = (xh, yh)."""
        theta_max = np.radians(self.fov_deg)
        shape = np.shape(xh)
        xh, yh = np.ravel(xh), np.ravel(yh)
        theta, phi = np.ravel(theta).copy(), np.ravel(phi).copy()
        # only rays that start inside (or just outside) the field of view are refined
        idx = np.flatnonzero(np.isfinite(theta) & (theta <= theta_max + 0.05))
        vx = theta[idx] * np.cos(phi[idx])
        vy = theta[idx] * np.sin(phi[idx])
        tx, ty = xh[idx], yh[idx]
        h = 1e-7
        tol = 1e-7 / max(self.alpha_x_px, self.alpha_y_px)
        act = np.arange(idx.size)
        for _ in range(max_iter):
            if act.size == 0:
                break
            ax, ay = vx[act], vy[act]
            fx, fy = self._forward_v(ax, ay)
            ex, ey = fx - tx[act], fy - ty[act]
            keep = np.hypot(ex, ey) >= tol
            act, ax, ay, fx, fy, ex, ey = (a[keep] for a in (act, ax, ay, fx, fy, ex, ey))
            if act.size == 0:
                break
            px_, py_ = self._forward_v(ax + h, ay)
            qx_, qy_ = self._forward_v(ax, ay + h)
            j11, j21 = (px_ - fx) / h, (py_ - fy) / h
            j12, j22 = (qx_ - fx) / h, (qy_ - fy) / h
            det = j11 * j22 - j12 * j21
            with np.errstate(invalid="ignore", divide="ignore"):
                dvx = (j22 * ex - j12 * ey) / det
                dvy = (-j21 * ex + j11 * ey) / det
            step = np.hypot(dvx, dvy)
            scale = np.where(step > 0.2, 0.2 / np.where(step > 0, step, 1.0), 1.0)
            vx[act] = ax - np.nan_to_num(dvx * scale)
            vy[act] = ay - np.nan_to_num(dvy * scale)
        fx, fy = self._forward_v(vx, vy)
        err = np.hypot(fx - tx, fy - ty)
        th = np.hypot(vx, vy)
        theta[:] = np.nan
        theta[idx] = np.where(err < 1e-3 / max(self.alpha_x_px, self.alpha_y_px), th, np.nan)
        phi[idx] = np.arctan2(vy, vx)
        return theta.reshape(shape), phi.reshape(shape)

    def view_directions(self, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        """(zenith_deg, azimuth_deg) rasters (height, width) of every pixel centre; NaN outside
        the field of view. ``height``/``width`` may differ from ``image_size`` only if equal."""
        if (int(width), int(height)) != self.image_size:
            raise BadInputError("view_directions", f"raster {width}x{height} differs from the "
                                f"model's image_size {self.image_size}")
        yy, xx = np.mgrid[0:height, 0:width].astype(float)
        return self.backproject(xx, yy)

    def with_backward_fit(self, *, n_radii: int = 60, n_azimuths: int = 72) -> CameraModel:
        """Fit the backward model coefficients b, q (section 3.5.3) to forward-model points.

        Synthetic points cover the whole image circle (camera field angles 0..``fov_deg``,
        all azimuths); b2..b9 and q1..q5 are found by Levenberg-Marquardt (scipy), started at
        b = k as in the seed.
        """
        from scipy.optimize import least_squares

        if not (any(self.k) or any(self.p)):
            return self.replace(b=(), q=())
        th = np.linspace(0.0, np.radians(self.fov_deg), n_radii)[1:]
        ph = np.linspace(-np.pi, np.pi, n_azimuths, endpoint=False)
        T, P = np.meshgrid(th, ph)
        T, P = T.ravel(), P.ravel()
        xh, yh = forward_calibrated(T, P, self.projection, self.k_array, self.p_array)
        r = np.hypot(xh, yh)
        c, s = xh / r, yh / r
        g_true = g_forward(T, self.projection)
        ct, st = np.cos(P), np.sin(P)

        def resid(beta):
            b, q = beta[:N_BACK_RADIAL], beta[N_BACK_RADIAL:]
            dx, dy = decentering(r, c, s, q)
            ux, uy = xh - dx, yh - dy
            rh = np.hypot(ux, uy)
            g = rh - np.polynomial.polynomial.polyval(r, np.r_[0.0, 0.0, b])
            # residuals in the calibrated plane: radius and tangential direction errors
            return np.r_[g - g_true, rh * (uy / rh * ct - ux / rh * st)]

        beta0 = np.r_[self.k_array, -self.p_array[:2], 0.0, 0.0, 0.0]
        sol = least_squares(resid, beta0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                            max_nfev=4000)
        return self.replace(b=tuple(sol.x[:N_BACK_RADIAL]), q=tuple(sol.x[N_BACK_RADIAL:]))


def as_model(obj: CameraModel | Mapping[str, Any] | str) -> CameraModel:
    """Accept a model, its dict or its JSON text."""
    if isinstance(obj, CameraModel):
        return obj
    if isinstance(obj, str):
        obj = json.loads(obj)
    if isinstance(obj, Mapping):
        return CameraModel.from_dict(obj)
    raise BadInputError("camera model", f"cannot build a CameraModel from {type(obj).__name__}")

