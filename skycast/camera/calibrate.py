"""Sun-based calibration of the camera model (seed section 3.5) and its metrics (section 3.6.1).

Procedure (section 3.5):

1. Intrinsic initialisation (section 3.5.1.4): principal point and radius of the image circle by a
   Hough circle transform (:func:`hough_image_circle`, eqs. 3.20-3.21), or the centre and inscribed
   circle of the frame when only a sun track is available.
2. Pose (section 3.5.1.5): the rays of the measured sun pixels under K0 (eqs. 3.23-3.24) and the
   sun directions give the rotation by the Direct Linear Transform with Hartley normalisation
   (eq. 3.22, :func:`dlt_rotation`), projected onto the nearest orthogonal matrix. The sun is at
   infinity, so the translation t of eq. 3.22 is not observable and is held at zero.
3. Three-stage Levenberg-Marquardt (section 3.5.2, scipy ``least_squares(method="lm")``):
   stage 1 K and pose; stage 2 adds the residual radial polynomial k2..k9; stage 3 adds the
   decentering p1..p4. The three constraints of section 3.5.2 (orthogonality of the residual
   polynomial to g_o, circularity of the theta_max ellipse, monotonicity of r_hat) are added as
   penalty residuals (the residuals, penalties and their analytic Jacobian:
   :mod:`skycast.camera._calibrate_problem`).

Beyond the seed: with ``select="bic"`` (the default) the stages are added one at a time while
the Bayesian information criterion keeps falling, and the stage with the lowest BIC is returned,
so a single noisy arc does not buy distortion terms it cannot support (the seed always keeps the
last stage; ``select="full"`` reproduces that).

References
----------
Urquhart, B. (2014), PhD dissertation, UC San Diego, chapter 3.
Hartley, R. (1997). In defense of the eight-point algorithm. IEEE TPAMI 19, 580-593.
doi:10.1109/34.601246
Hartley, R., Zisserman, A. (2004). Multiple View Geometry in Computer Vision, 2nd ed.
doi:10.1017/CBO9780511811685
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from skycast.camera._calibrate_problem import _MIRROR, _orth_integrals, _Problem
from skycast.camera.initial import dlt_rotation, unit_rays
from skycast.camera.model import N_DECENTER, N_RADIAL, CameraModel
from skycast.camera.track import MIN_TRACK_POINTS, error_metrics
from skycast.errors import BadInputError
from skycast.geometry.projections import g_forward
from skycast.geometry.rays import directions

__all__ = ["CalibrationResult", "calibrate"]


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Attributes
    ----------
    model : CameraModel
        The selected model (backward model fitted).
    rmse_px, mae_px, std_px : float
        Eq. 3.25 over every input point (the displacements between ``predicted_*`` and the
        input, rejected outliers included).
    rmse_used_px : float
        Eq. 3.25a over the points that entered the fit.
    n_points : int
        Number of input points; ``n_used`` of them entered the fit.
    predicted_x_px, predicted_y_px : ndarray
        The model's sun pixel for every input point, in input order.
    stage : int
        Selected stage (1: K + pose, 2: + radial k, 3: + decentering p).
    stages : list of dict
        Per-stage rmse_px, bic and number of parameters.
    used : ndarray of bool
        Points that entered the final fit (False: rejected outliers).
    """

    model: CameraModel
    rmse_px: float
    mae_px: float
    std_px: float
    rmse_used_px: float
    n_points: int
    n_used: int
    predicted_x_px: np.ndarray
    predicted_y_px: np.ndarray
    stage: int
    stages: list[dict[str, Any]]
    used: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary: metrics, predictions and the contract's parameters."""
        m = self.model
        return {
            "rmse_px": self.rmse_px, "mae_px": self.mae_px, "std_px": self.std_px,
            "n_points": self.n_points, "n_used": self.n_used, "rmse_used_px": self.rmse_used_px,
            "predicted_x_px": [None if not np.isfinite(v) else float(v)
                               for v in self.predicted_x_px],
            "predicted_y_px": [None if not np.isfinite(v) else float(v)
                               for v in self.predicted_y_px],
            "alpha_x_px": m.alpha_x_px, "alpha_y_px": m.alpha_y_px, "skew": m.skew,
            "x0_px": m.x0_px, "y0_px": m.y0_px, "tilt_deg": m.tilt_deg,
            "tilt_azimuth_deg": m.tilt_azimuth_deg, "rotation_deg": m.rotation_deg,
            "projection": m.projection, "mirrored": m.mirrored, "stage": self.stage,
            "stages": self.stages, "model": m.to_dict(),
        }


def _lm(pr: _Problem, beta0, max_nfev):
    from scipy.optimize import least_squares

    return least_squares(pr.residuals, beta0, jac=pr.jacobian, method="lm", x_scale="jac",
                         max_nfev=max_nfev, xtol=1e-8, ftol=1e-8)


def calibrate(x_px, y_px, zenith_deg, azimuth_deg, *, projection: str = "equisolid",
              image_size: tuple[int, int], mirrored: bool = False,
              center_xy_px: tuple[float, float] | None = None, radius_px: float | None = None,
              fov_deg: float = 90.0, stages: int = 3, select: str = "bic",
              constraint_weights: dict[str, float] | None = None,
              reject_outliers: float | None = 5.0, fit_backward: bool = True,
              max_tilt_deg: float = 45.0,
              max_nfev: int = 400) -> CalibrationResult:
    """Calibrate the camera model from sun pixels and sun directions (seed section 3.5).

    Parameters
    ----------
    x_px, y_px : array_like, shape (n,)
        Measured sun pixels (column, row).
    zenith_deg, azimuth_deg : array_like, shape (n,)
        Sun directions at the image times (e.g. :func:`skycast.camera.solar.sun_position`).
    projection : str
        Nominal lens projection g_o (eq. 3.8).
    image_size : (int, int)
        (width, height) [px].
    mirrored : bool
        The image is a mirror image (dome-mirror imager).
    center_xy_px, radius_px : optional
        Image circle from :func:`hough_image_circle` (centre x, y and radius of the 90 deg ring).
        Default: the frame centre and the inscribed circle.
    fov_deg : float
        theta_max of eq. 3.20 and of the constraints [deg].
    stages : int
        Number of LM stages run (1, 2 or 3; section 3.5.2).
    select : {"bic", "full"}
        Forward selection by BIC (stop adding stages once BIC stops falling, return the lowest),
        or always run and return the last stage (the seed).
    constraint_weights : dict, optional
        Weights of the ``orthogonality``, ``circularity`` and ``monotonicity`` penalties and of
        the weak ``decenter_ridge`` on p3, p4.
    reject_outliers : float or None
        Points whose stage-1 residual exceeds its median by this many robust standard deviations
        (1.4826 MAD; the limit is at least 1 px) are left out of the fit (clouds near the sun).
        Gaussian noise leaves nearly every point in (the default 5 drops one point in about
        25,000); None keeps every point.
    fit_backward : bool
        Also fit the backward model (section 3.5.3).
    max_tilt_deg : float
        Stage-1 solutions whose optical axis is further than this from the zenith are refused
        (a sky camera looks up; one day's arc also fits some mirrored cameras looking at the
        horizon).
    max_nfev : int
        Function-evaluation limit per LM stage (times the number of parameters + 1).

    Returns
    -------
    CalibrationResult
    """
    x = np.asarray(x_px, float).ravel()
    y = np.asarray(y_px, float).ravel()
    zen = np.asarray(zenith_deg, float).ravel()
    az = np.asarray(azimuth_deg, float).ravel()
    n_in = x.size
    if not (y.size == zen.size == az.size == n_in):
        raise BadInputError("sun track", "x_px, y_px, zenith_deg and azimuth_deg differ in length")
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(zen) & np.isfinite(az)
    if ok.sum() < MIN_TRACK_POINTS:
        raise BadInputError("sun track", f"need at least {MIN_TRACK_POINTS} valid sun positions, "
                            f"got {ok.sum()}")
    if select not in ("bic", "full"):
        raise BadInputError("select", f"unknown selection {select!r}; use 'bic' or 'full'")
    if stages not in (1, 2, 3):
        raise BadInputError("stages", f"stages must be 1, 2 or 3, got {stages}")
    if projection == "perspective" and fov_deg >= 90.0:
        raise BadInputError("fov_deg", "a perspective lens cannot see 90 deg off axis: give a "
                            "field angle fov_deg below 90 deg")
    W, H = int(image_size[0]), int(image_size[1])
    if center_xy_px is None:
        center_xy_px = ((W - 1) / 2.0, (H - 1) / 2.0)
    if radius_px is None:
        radius_px = min(W, H) / 2.0
    theta_max = math.radians(fov_deg)
    weights = {"orthogonality": 10.0, "circularity": 1.0, "monotonicity": 10.0,
               "decenter_ridge": 0.01}
    weights.update(constraint_weights or {})
    D = directions(zen, az)

    used = ok.copy()
    g_max = float(g_forward(np.array(theta_max), projection))

    def init_beta(cx, cy, rad, mirror):
        """Eqs. 3.20-3.24 and the DLT for one trial image circle and handedness."""
        alpha = rad / g_max
        xh = (x[used] - cx) / alpha
        yh = (y[used] - cy) / alpha
        rays = unit_rays(xh, yh, projection)
        Rr = dlt_rotation(rays, D[used], det=-1 if mirror else 1)
        R0 = _MIRROR @ Rr if mirror else Rr
        return np.array([alpha, alpha, 0.0, cx, cy, 0.0, 0.0, 0.0]), R0

    def problem(R0, mirror=mirrored):
        return _Problem(D=D[used], x=x[used], y=y[used], projection=projection,
                        mirrored=mirror, R0=R0, theta_max=theta_max,
                        orth_I=_orth_integrals(projection, theta_max), weights=weights)

    def stage1(mirror):
        """Stage 1 from a few trial radii around the initial circle (a poor circle is common
        when only the frame size is known)."""
        best = None
        for f in (1.0, 0.85, 1.15, 0.7):
            beta0, R0 = init_beta(center_xy_px[0], center_xy_px[1], radius_px * f, mirror)
            pr = problem(R0, mirror)
            b1 = _lm(pr, beta0, max_nfev * 9).x
            if b1[0] < 0 and b1[1] < 0:
                # both focal lengths negative: the same camera turned by 180 deg about its axis
                b1 = b1.copy()
                b1[[0, 1, 2]] *= -1.0
                b1[[5, 6]] *= -1.0
                pr = problem(np.diag([-1.0, -1.0, 1.0]) @ R0, mirror)
            px, py = pr.predict(b1)
            rm = error_metrics(px - pr.x, py - pr.y)["rmse_px"]
            tilt = math.degrees(math.acos(float(np.clip(pr.rotation(b1[5:8])[2, 2], -1, 1))))
            if b1[0] <= 0 or b1[1] <= 0 or tilt > max_tilt_deg:
                # one negative focal length (the other handedness), or a camera looking at the
                # horizon: a single day's arc admits such mirror-like solutions
                rm = math.inf
            if best is None or rm < best[0]:
                best = (rm, b1, pr)
            if rm < 0.01 * radius_px:
                break
        return best

    best = stage1(mirrored)
    if best[0] > 0.03 * radius_px:
        # a poor fit: is the track of the other handedness (a mirror image, or x/y swapped)?
        other = stage1(not mirrored)
        if other[0] < 0.5 * best[0]:
            hint = ("declare the camera not mirrored" if mirrored
                    else "declare the camera mirrored (a mirror image?)")
            raise BadInputError(
                "sun track", f"the track has the opposite handedness of the declared camera "
                f"(RMSE {other[0]:.3g} px, against "
                f"{'no valid fit' if not math.isfinite(best[0]) else f'{best[0]:.3g} px'} as "
                f"declared): {hint}, or check that x is the column and y the row")
    if not math.isfinite(best[0]):
        d = D[used]
        span = float(np.degrees(np.arccos(np.clip(np.min(d @ d.T), -1.0, 1.0))))
        short = (f"; the track spans only {span:.0f} deg of sky, a calibration needs most of a "
                 "day's arc" if span < 60.0 else "")
        raise BadInputError("sun track", "stage 1 did not converge to an upward-looking camera "
                            f"(positive focal lengths, tilt below {max_tilt_deg} deg); check "
                            "the image size, the projection and that x is the column and y the "
                            f"row{short}")
    _, beta1, pr = best

    if reject_outliers is not None:
        px, py = pr.predict(beta1)
        res = np.full(n_in, np.nan)
        res[used] = np.hypot(px - pr.x, py - pr.y)
        mad = 1.4826 * np.nanmedian(np.abs(res[used] - np.nanmedian(res[used])))
        lim = np.nanmedian(res[used]) + reject_outliers * max(mad, 1e-9)
        lim = max(lim, 1.0)
        keep = used & (res <= lim)
        if keep.sum() >= 12 and keep.sum() < used.sum():
            used = keep
            pr = dataclasses.replace(pr, D=D[used], x=x[used], y=y[used])
            beta1 = _lm(pr, beta1, max_nfev * 9).x

    n_obs = 2 * int(used.sum())
    n_par = {1: 8, 2: 8 + N_RADIAL - 1, 3: 8 + N_RADIAL - 1 + N_DECENTER}  # -1: orthogonality
    summary: list[dict[str, Any]] = []

    def record(i, b):
        px, py = pr.predict(b)
        m = error_metrics(px - pr.x, py - pr.y)
        sse = float(np.sum((px - pr.x) ** 2 + (py - pr.y) ** 2))
        bic = n_obs * math.log(max(sse, 1e-300) / n_obs) + n_par[i] * math.log(n_obs)
        summary.append({"stage": i, "rmse_px": m["rmse_px"], "bic": bic, "n_params": n_par[i]})

    fits = [beta1]
    record(1, beta1)
    for st, extra, nf in ((2, N_RADIAL, 17), (3, N_DECENTER, 21)):
        if stages < st:
            break
        if select == "bic" and len(summary) >= 2 and summary[-1]["bic"] >= summary[-2]["bic"]:
            break  # forward selection: the previous stage did not pay for its parameters
        b = _lm(pr, np.r_[fits[-1], np.zeros(extra)], max_nfev * nf).x
        fits.append(b)
        record(st, b)
    if select == "bic":
        stage = 1 + int(np.argmin([s["bic"] for s in summary]))
    else:
        stage = len(fits)
    beta = fits[stage - 1]
    model = pr.model(beta, (W, H), fov_deg)
    if fit_backward:
        model = model.with_backward_fit()
    # predictions for every input point, in input order
    pxa = np.full(n_in, np.nan)
    pya = np.full(n_in, np.nan)
    fin = np.isfinite(zen) & np.isfinite(az)
    px, py = pr.predict(beta, D[fin])
    pxa[fin], pya[fin] = px, py
    m = error_metrics(pxa - x, pya - y)
    mu = error_metrics(pxa[used] - x[used], pya[used] - y[used])
    return CalibrationResult(model=model, rmse_px=m["rmse_px"], mae_px=m["mae_px"],
                             std_px=m["std_px"], rmse_used_px=mu["rmse_px"], n_points=n_in,
                             n_used=int(used.sum()),
                             predicted_x_px=pxa, predicted_y_px=pya, stage=stage,
                             stages=summary, used=used)


