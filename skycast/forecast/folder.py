"""Folder mode: a GHI forecast at the camera from nothing but images and a measurement series.

Pure pieces of ``skycast forecast-folder`` (the orchestration is
``skycast.tasks.forecast_folder``):

1. **Camera geometry from the sun** (chapter 3): :func:`fit_sun_geometry` fits the camera model
   to the sun's image positions in the folder and the sun's true directions at the image
   times (:func:`skycast.camera.calibrate.calibrate`, seeded with the sky circle). A fit is
   accepted only when it is plausible (axis within 15 deg of the zenith, principal point
   within 10 % of the circle radius of the circle's centre, median residual below 2 % of the
   radius); else the ideal lens of the sky circle with the rotation (and mirroring) fitted to
   the sun positions (:func:`fit_rotation`); with fewer than three sun positions, image up =
   north is **assumed**. Which one was used is reported.
2. **Footprint targets** (:func:`footprint_targets`): the forecast is for the camera's own
   location, whose sun ray crosses the cloud layer at ``H tan(theta_s) (sin phi_s,
   cos phi_s)`` (eq. 6.2). For a target at the camera the cloud height cancels (the map and the
   measured motion both scale with the assumed height), so an assumed height serves. The
   point is widened to a disc on the ground whose radius grows with the horizon,
   ``0.1 H + 0.15 |V| h``, covering the advection's uncertainty; the forecast is the
   class-fraction-weighted clear-sky index of that disc (section 6.2), not a binary state.
   **The class clear-sky indices**: the kt modes of the last two hours (section 6.4) by
   default; optionally (:func:`learned_transmissivities`) fitted on the issuer's own earlier
   forecasts that are already verified (ridge least squares, shrunk toward the kt modes), so
   the images' classes mean what this camera's record says they mean (a detector that calls
   thick cumulus thin; a 5-min GHI series whose two hours hold too few samples for a kt
   density). On the held-out twin day of docs/FORECAST.md the learned indices scored below
   the modes at 5 and 15 min, hence the default.
3. **Blend with the measurements** (:func:`blend_weights`): the image forecast ``x_img``, the
   smart-persistence index ``k_sp`` and the mean index of the last two hours ``k_2h`` are
   combined as ``k = k_sp + a_2h (k_2h - k_sp) + a_img (x_img - k_sp)`` with weights fitted at
   each issue by ridge least squares on the issuer's own earlier forecasts whose outcome is
   already measured (only data at or before the issue), weighted by the clear-sky GHI squared
   (GHI errors). The weights are bounded to ``[0, 1]`` with ``a_2h + a_img <= 1``. The ridge
   shrinks them toward a prior that needs no verified forecast (:func:`blend_prior`): the
   image forecast alone, ``a_img = 1``, ``a_2h = 0``. Its unseen sky (beyond the map, advected
   in from outside the view) is already the series' own predictor, persistence relaxed toward
   the two-hour mean, ``k_sp + (1 - r(h)) (k_2h - k_sp)`` with ``r(h)`` the measured series'
   autocorrelation at the horizon over the last two hours
   (:func:`skycast.forecast.fill.lag_autocorrelation`), so an equal-weight average with that
   predictor (Clemen 1989) would count it twice; on a twin day it scored below the image
   forecast alone at every horizon (docs/FORECAST.md). With too few
   verified earlier forecasts the weights are the prior. So where the images verify badly (a
   misread camera, overcast, no motion) the weight of the images falls toward zero and the
   forecast toward the series' own best guess; the weights are reported.

References
----------
Urquhart, B. (2014), chapter 3, sections 6.2-6.4.
Clemen, R. T. (1989). Combining forecasts: a review and annotated bibliography.
International Journal of Forecasting 5(4), 559-583. doi:10.1016/0169-2070(89)90012-5
Pedro, H. T. C., Coimbra, C. F. M. (2012). Assessment of forecasting techniques for solar
power production with no exogenous inputs. Solar Energy 86(7), 2017-2028.
doi:10.1016/j.solener.2012.04.004
"""

from __future__ import annotations

import numpy as np

from skycast.camera.model import CameraModel
from skycast.forecast.targets import ForecastTargets, build_targets

__all__ = ["fit_sun_geometry", "fit_rotation", "footprint_targets", "footprint_radius_m",
           "blend_weights", "blend", "learned_transmissivities", "sun_in_frame",
           "ASSUMED_HEIGHT_M"]

ASSUMED_HEIGHT_M = 1500.0
"""Cloud height of folder mode when none is given [m] (it cancels at the camera)."""


def sun_in_frame(rgb: np.ndarray, sky: np.ndarray, *, px_per_deg: float
                 ) -> tuple[float, float] | None:
    """The sun's image position (x, y) [px] in one folder image for the geometry fit (step 1),
    or None: a night frame (:func:`skycast.detect.frame.is_night`) or no sun found
    (:func:`skycast.detect.sky_region.find_sun_mask`, the per-image step's sun finder)."""
    from skycast.detect.frame import is_night
    from skycast.detect.sky_region import find_sun_mask

    if is_night(rgb, sky):
        return None
    c, _ = find_sun_mask(rgb, sky, px_per_deg=px_per_deg)
    return None if c is None else (float(c[0]), float(c[1]))


def _median_px(model: CameraModel, xy: np.ndarray, zen: np.ndarray, az: np.ndarray) -> float:
    x, y = model.project(zen, az)
    d = np.hypot(x - xy[:, 0], y - xy[:, 1])
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size else float("inf")


def fit_rotation(circle: tuple[float, float, float], shape: tuple[int, int], xy, zen, az, *,
                 projection: str = "equisolid",
                 mirrored: bool | None = None) -> tuple[CameraModel, float]:
    """The ideal lens of the sky circle (x, y, r) with the rotation and mirroring that place the
    sun best (grid search, 1 deg then 0.05 deg; ``mirrored`` given: only that); returns
    (model, median residual [px])."""
    h, w = shape
    xy = np.asarray(xy, float).reshape(-1, 2)
    zen = np.asarray(zen, float)
    az = np.asarray(az, float)
    best = (np.inf, 0.0, bool(mirrored))
    for mir in (False, True) if mirrored is None else (bool(mirrored),):
        for rot in np.arange(0.0, 360.0, 1.0):
            m = CameraModel.simple(projection=projection, image_size=(w, h),
                                   center_xy_px=circle[:2], radius_px=circle[2],
                                   rotation_deg=float(rot), mirrored=mir)
            r = _median_px(m, xy, zen, az)
            if r < best[0]:
                best = (r, float(rot), mir)
    r0, rot0, mir = best
    for rot in np.arange(rot0 - 1.0, rot0 + 1.0001, 0.05):
        m = CameraModel.simple(projection=projection, image_size=(w, h), center_xy_px=circle[:2],
                               radius_px=circle[2], rotation_deg=float(rot % 360.0),
                               mirrored=mir)
        r = _median_px(m, xy, zen, az)
        if r < best[0]:
            best = (r, float(rot % 360.0), mir)
    model = CameraModel.simple(projection=projection, image_size=(w, h), center_xy_px=circle[:2],
                               radius_px=circle[2], rotation_deg=best[1], mirrored=best[2])
    return model, float(best[0])


def fit_sun_geometry(circle: tuple[float, float, float], shape: tuple[int, int], xy, zen, az,
                     *, min_points: int = 12, projection: str = "equisolid",
                     rotation_deg: float | None = None,
                     mirrored: bool | None = None) -> tuple[CameraModel, dict]:
    """Camera model of a folder from its sun positions (module docstring, step 1).

    With ``rotation_deg`` the orientation is given, not fitted: the ideal lens of
    ``projection`` on the sky circle, axis vertical, that rotation (``CameraModel``'s
    ``rotation_deg``), ``mirrored`` (default False); the sun positions then only give its
    median residual. Otherwise the full model, else the rotation and mirroring (``mirrored``
    fixes the latter), are fitted to the sun.

    Parameters
    ----------
    circle : (x, y, r)
        Sky circle [px] (centre column, row; radius of the 90 deg ring).
    shape : (h, w)
        Image shape [px].
    xy : array_like (n, 2)
        Detected sun centres (x = column, y = row) [px].
    zen, az : array_like (n,)
        True sun zenith and azimuth at those images [deg].

    Returns
    -------
    model : CameraModel
    info : dict
        ``{"method": "calibration" | "rotation" | "assumed", "n_sun": n,
        "median_residual_px": ..., "note": "..."}``.
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    zen = np.asarray(zen, float)
    az = np.asarray(az, float)
    ok = np.isfinite(xy).all(axis=1) & np.isfinite(zen) & np.isfinite(az) & (zen < 85.0)
    xy, zen, az = xy[ok], zen[ok], az[ok]
    n = int(xy.shape[0])
    h, w = shape
    r = float(circle[2])
    if rotation_deg is not None:
        m = CameraModel.simple(projection=projection, image_size=(w, h),
                               center_xy_px=circle[:2], radius_px=r,
                               rotation_deg=float(rotation_deg) % 360.0,
                               mirrored=bool(mirrored))
        med = _median_px(m, xy, zen, az) if n else float("nan")
        return m, {"method": "given", "n_sun": n, "median_residual_px": med,
                   "note": f"ideal {projection} lens on the sky circle, axis vertical, rotation "
                           f"{float(rotation_deg) % 360.0:.1f} deg"
                           f"{' mirrored' if mirrored else ''} (given); median sun residual "
                           f"{med:.1f} px over {n} sun positions"}
    if n >= min_points:
        from skycast.camera.calibrate import calibrate
        from skycast.errors import SkycastError

        for mir in (False, True) if mirrored is None else (bool(mirrored),):
            try:
                res = calibrate(xy[:, 0], xy[:, 1], zen, az, projection=projection,
                                image_size=(w, h), mirrored=mir, center_xy_px=circle[:2],
                                radius_px=r, stages=2, fit_backward=False)
            except (SkycastError, ValueError, np.linalg.LinAlgError, RuntimeError):
                continue
            m = res.model
            med = _median_px(m, xy, zen, az)
            plausible = (m.tilt_deg < 15.0 and np.hypot(m.x0_px - circle[0],
                                                        m.y0_px - circle[1]) < 0.1 * r
                         and med < 0.02 * r and m.mirrored == mir)
            if plausible:
                return m, {"method": "calibration", "n_sun": n, "median_residual_px": med,
                           "note": f"camera model fitted to {n} sun positions (seed chapter "
                                   f"3): median residual {med:.1f} px, tilt "
                                   f"{m.tilt_deg:.1f} deg, rotation {m.rotation_deg % 360:.1f}"
                                   " deg"}
    if n >= 3:
        m, med = fit_rotation(circle, shape, xy, zen, az, projection=projection,
                              mirrored=mirrored)
        return m, {"method": "rotation", "n_sun": n, "median_residual_px": med,
                   "note": f"ideal {projection} lens on the sky circle, axis vertical (assumed); "
                           f"rotation {m.rotation_deg:.1f} deg"
                           f"{' mirrored' if m.mirrored else ''} fitted to {n} sun positions, "
                           f"median residual {med:.1f} px"}
    m = CameraModel.simple(projection=projection, image_size=(w, h), center_xy_px=circle[:2],
                           radius_px=r, mirrored=bool(mirrored))
    return m, {"method": "assumed", "n_sun": n, "median_residual_px": float("nan"),
               "note": f"only {n} sun positions: ideal {projection} lens on the sky circle, "
                       "axis vertical, image up = north, "
                       f"{'mirrored (given)' if mirrored else 'not mirrored'} (assumed; give "
                       "--rotation-deg to set the orientation)"}


def footprint_radius_m(horizon_s, speed_ms: float, height_m: float) -> np.ndarray:
    """Ground radius [m] of the forecast footprint: ``0.1 H + 0.15 |V| h``."""
    h = np.asarray(horizon_s, float)
    v = float(speed_ms) if np.isfinite(speed_ms) else 0.0
    return 0.1 * float(height_m) + 0.15 * abs(v) * h


def footprint_targets(radii_m, *, n_rings: int = 4, n_per_ring: int = 12) -> ForecastTargets:
    """One disc target per radius [m] centred on the camera (ground points on rings)."""
    parts = []
    for k, rad in enumerate(np.asarray(radii_m, float)):
        pts = [(0.0, 0.0, 0.0)]
        for j in range(1, n_rings + 1):
            rr = rad * j / n_rings
            m = n_per_ring * j
            a = 2 * np.pi * (np.arange(m) + 0.5 * (j % 2)) / m
            pts.extend(zip(rr * np.sin(a), rr * np.cos(a), np.zeros(m), strict=True))
        parts.append((f"disc{k}", "polygon", np.asarray(pts), 0.0, 180.0, None, None))
    return build_targets(parts)


def blend_prior(r_fill: np.ndarray) -> np.ndarray:
    """Prior blend weights ``[a_2h, a_img]`` (p, q, 2) of :func:`blend_weights` (module
    docstring, step 3): the image forecast alone, ``a_img = 1``, ``a_2h = 0``. Its unseen sky
    is already the series' own predictor (persistence relaxed toward the two-hour mean by
    ``r_fill``, the measured autocorrelation at each issue and horizon), so an equal-weight
    average with that predictor would count it twice."""
    r = np.asarray(r_fill, float)
    return np.stack([np.zeros_like(r), np.ones_like(r)], axis=-1)


def blend_weights(components: np.ndarray, observed: np.ndarray, issue_ns: np.ndarray,
                  valid_ns: np.ndarray, weight: np.ndarray, *, window_s: float = 10800.0,
                  min_pairs: int = 20, ridge: float = 0.1,
                  prior: np.ndarray | None = None,
                  rows: np.ndarray | None = None) -> np.ndarray:
    """Blend weights (p, q, 2) of ``[k_2h, x_img]`` against ``k_sp`` (module docstring, step 3).

    Parameters
    ----------
    components : ndarray (p, q, 3)
        ``k_sp``, ``k_2h``, ``x_img`` clear-sky index forecasts per issue and horizon [-]
        (NaN: not available; ``x_img`` NaN counts as ``k_sp``).
    observed : ndarray (p, q)
        Measured clear-sky index at each valid time (NaN: not measured).
    issue_ns : ndarray (p,), valid_ns : ndarray (p, q)
        Issue and valid times [ns]; increasing issues.
    weight : ndarray (p, q)
        Sample weights (the clear-sky GHI squared at the valid time).
    window_s : float
        Training window before each issue [s].
    min_pairs : int
        Fewer verified earlier forecasts: the prior.
    ridge : float
        Ridge penalty relative to the summed weight (shrinks toward the prior).
    prior : ndarray (p, q, 2), optional
        Prior weights ``[a_2h, a_img]`` (module docstring, step 3); default 0 (smart
        persistence).
    rows : ndarray of int, optional
        Only these rows (issues) are fitted, the others keep the prior; every row still
        trains the fitted ones. The archive forecast's rows of one issue (one per target)
        share their training set, so it fits one row per issue
        (:func:`skycast.forecast.combine.blend_archive_kt`).
    """
    return _blend_weights(components, observed, issue_ns, valid_ns, weight,
                          window_s=window_s, min_pairs=min_pairs, ridge=ridge, prior=prior,
                          rows=rows, running_sums=True)


def _blend_weights(components, observed, issue_ns, valid_ns, weight, *, window_s, min_pairs,
                   ridge, prior, rows, running_sums: bool) -> np.ndarray:
    """:func:`blend_weights`; ``running_sums=False`` selects every training set row by row
    (:func:`_fit_rows`, the reference of the running sums; ``bench/forecast_kernels.py``)."""
    c = np.asarray(components, float)
    p, q, _ = c.shape
    ksp = c[..., 0]
    d2h = c[..., 1] - ksp
    dim = np.where(np.isfinite(c[..., 2]), c[..., 2] - ksp, 0.0)
    y = np.asarray(observed, float) - ksp
    wt = np.asarray(weight, float)
    good = np.isfinite(y) & np.isfinite(d2h) & np.isfinite(wt) & (wt > 0)
    pri = np.zeros((p, q, 2)) if prior is None else np.nan_to_num(
        np.broadcast_to(np.asarray(prior, float), (p, q, 2)))
    out = pri.copy()
    win = int(window_s * 1e9)
    fit = np.arange(p) if rows is None else np.asarray(rows, np.int64).ravel()
    it = np.asarray(issue_ns, np.int64)
    vn = np.asarray(valid_ns, np.int64)
    for k in range(q):
        g = np.flatnonzero(good[:, k])
        if running_sums and np.all(np.diff(it[g]) >= 0) and np.all(np.diff(vn[g, k]) >= 0):
            _fit_windows(out, k, g, fit, it, vn[:, k], d2h[:, k], dim[:, k], y[:, k],
                         wt[:, k], pri, win=win, min_pairs=min_pairs, ridge=ridge)
        else:  # times out of order: each issue's training set selected row by row
            _fit_rows(out, k, good[:, k], fit, it, vn[:, k], d2h[:, k], dim[:, k], y[:, k],
                      wt[:, k], pri, win=win, min_pairs=min_pairs, ridge=ridge)
    return out


def _fit_windows(out, k, g, fit, it, vk, x1, x2, y, w, pri, *, win, min_pairs, ridge) -> None:
    """:func:`blend_weights` at horizon ``k`` for the rows ``fit`` when the usable rows ``g``
    are in time order (issues and outcome times non-decreasing): each issue's training set
    (usable rows with outcome time <= the issue and issue time >= issue - window) is then one
    run of ``g``, and its weighted sums are differences of running sums (linear in the rows,
    not quadratic); the same normal equations as :func:`_fit_rows`, solved in closed form."""
    x1, x2, y, w = x1[g], x2[g], y[g], w[g]
    terms = np.stack([np.ones_like(w), w, w * x1 * x1, w * x1 * x2, w * x2 * x2, w * x1 * y,
                      w * x2 * y, x1 * x1, x2 * x2])
    cum = np.concatenate([np.zeros((terms.shape[0], 1)), np.cumsum(terms, axis=1)], axis=1)
    t = it[fit]
    hi = np.searchsorted(vk[g], t, side="right")
    lo = np.searchsorted(it[g], t - win, side="left")
    hi = np.maximum(hi, lo)
    n, sw, sxx, sxz, szz, sxy, szy, sx2, sz2 = cum[:, hi] - cum[:, lo]
    ok = n >= max(min_pairs, 1)
    if not ok.any():
        return
    f, n, mw = fit[ok], n[ok], sw[ok] / n[ok]
    lam = ridge * n * np.maximum(1e-6, (sx2[ok] + sz2[ok]) / (2.0 * n))
    a11, a12, a22 = sxx[ok] / mw + lam, sxz[ok] / mw, szz[ok] / mw + lam
    b1 = sxy[ok] / mw + lam * pri[f, k, 0]
    b2 = szy[ok] / mw + lam * pri[f, k, 1]
    det = a11 * a22 - a12 * a12
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.stack([(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det], axis=-1)
    solved = np.isfinite(a).all(axis=1) & (det != 0)  # a singular system keeps the prior
    a = np.clip(a[solved], 0.0, 1.0)
    out[f[solved], k] = a / np.maximum(a.sum(axis=1, keepdims=True), 1.0)


def _fit_rows(out, k, good, fit, it, vk, x1, x2, y, w, pri, *, win, min_pairs, ridge) -> None:
    """:func:`blend_weights` at horizon ``k``, each fitted row's training set selected from
    every row (any time order)."""
    for i in fit:
        t = it[i]
        sel = good & (vk <= t) & (it >= t - win)
        if sel.sum() < min_pairs:
            continue
        X = np.column_stack([x1[sel], x2[sel]])
        ws = w[sel]
        W = ws / ws.mean()
        lam = ridge * sel.sum() * max(1e-6, float(np.mean(X * X)))
        A = (X * W[:, None]).T @ X + lam * np.eye(2)
        b = (X * W[:, None]).T @ y[sel] + lam * pri[i, k]
        try:
            a = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            continue
        a = np.clip(a, 0.0, 1.0)
        s = a.sum()
        out[i, k] = a / s if s > 1.0 else a


def blend(components: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``k_sp + a_2h (k_2h - k_sp) + a_img (x_img - k_sp)`` (p, q); NaN parts count as k_sp."""
    c = np.asarray(components, float)
    ksp = c[..., 0]
    d2h = np.where(np.isfinite(c[..., 1]), c[..., 1] - ksp, 0.0)
    dim = np.where(np.isfinite(c[..., 2]), c[..., 2] - ksp, 0.0)
    return ksp + weights[..., 0] * d2h + weights[..., 1] * dim


def learned_transmissivities(fractions: np.ndarray, fill_kt: np.ndarray, observed: np.ndarray,
                             issue_ns: np.ndarray, known_ns: np.ndarray, prior: np.ndarray,
                             weight: np.ndarray, *, window_s: float = 10800.0,
                             min_pairs: int = 12, ridge: float = 0.005,
                             min_known: float = 0.25, kt_max: float = 1.15) -> np.ndarray:
    """Clear, thin and thick clear-sky indices (p, q, 3) learned from the images' own verified
    forecasts (module docstring, step 2b).

    The fraction-weighted clear-sky index of section 6.2, ``kt = f_clear kt_clear + f_thin
    kt_thin + f_thick kt_thick + f_unknown kt_fill``, is linear in the three characteristic
    indices. The seed takes them from the modes of the measured kt density (section 6.4,
    figure 6.9); here they are also fitted, per issue and horizon, by ridge least squares on the
    issuer's own earlier forecasts whose outcome is already measured (``known_ns <=`` the
    issue, within ``window_s``): ``y - f_unknown kt_fill = F a`` with the pairs' class
    fractions ``F`` (rows with at least ``min_known`` of the disc seen), weighted by
    ``weight`` (the clear-sky GHI squared: GHI errors), shrunk toward ``prior`` (the kt modes)
    by ``ridge`` times the number of pairs. So a camera whose detector calls thick cumulus
    "thin" (the real images of docs/DETECT.md), a clear sky whose circumsolar glare is read as
    cloud, or a horizon at which the advected classes are only loosely related to the outcome
    gets the indices its own record supports; with fewer than ``min_pairs`` verified pairs the
    prior. The result is clipped to ``[0, kt_max]`` and ordered ``thick <= thin <= clear``.

    Parameters
    ----------
    fractions : ndarray (p, q, 4)
        Clear, thin, thick, unknown fractions of each issue's footprint at each horizon.
    fill_kt : ndarray (p, q)
        Clear-sky index of the unknown share [-].
    observed : ndarray (p, q)
        Measured clear-sky index at the valid times (NaN: not measured).
    issue_ns : ndarray (p,)
        Issue times [ns], increasing.
    known_ns : ndarray (p, q)
        When each observation was measured [ns] (it may be used from then on).
    prior : ndarray (p, 3)
        The kt modes' (clear, thin, thick) per issue.
    weight : ndarray (p, q)
        Sample weights.
    """
    f = np.asarray(fractions, float)
    p, q, _ = f.shape
    pri = np.broadcast_to(np.asarray(prior, float).reshape(p, 1, 3), (p, q, 3))
    out = pri.copy()
    fill = np.asarray(fill_kt, float)
    y = np.asarray(observed, float) - f[..., 3] * np.where(np.isfinite(fill), fill, 0.0)
    wt = np.asarray(weight, float)
    good = (np.isfinite(y) & np.isfinite(fill) & np.isfinite(wt) & (wt > 0)
            & np.isfinite(f).all(axis=-1) & (f[..., :3].sum(axis=-1) >= min_known))
    win = int(window_s * 1e9)
    known = np.asarray(known_ns, np.int64)
    for k in range(q):
        for i in range(p):
            t = issue_ns[i]
            sel = good[:, k] & (known[:, k] <= t) & (issue_ns >= t - win)
            n = int(sel.sum())
            if n < min_pairs:
                continue
            X = f[sel, k, :3]
            w = wt[sel, k]
            W = w / w.mean()
            lam = ridge * n
            A = (X * W[:, None]).T @ X + lam * np.eye(3)
            b = (X * W[:, None]).T @ y[sel, k] + lam * pri[i, k]
            try:
                a = np.linalg.solve(A, b)
            except np.linalg.LinAlgError:
                continue
            a = np.clip(a, 0.0, kt_max)
            clear = a[0]
            thick = min(a[2], clear)
            out[i, k] = (clear, float(np.clip(a[1], thick, clear)), thick)
    return out
