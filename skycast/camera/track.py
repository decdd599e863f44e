"""Sun tracks: error metrics (seed section 3.6.1, eqs. 3.19 and 3.25), rejection of false suns
before a fit, the tolerances a calibration from archived detections uses, and the drift check.

References
----------
Urquhart, B. (2014), PhD dissertation, UC San Diego, sections 3.5-3.6.
Fischler, M. A., Bolles, R. C. (1981). Random sample consensus. Commun. ACM 24, 381-395.
doi:10.1145/358669.358692
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from skycast.camera.model import CameraModel

__all__ = ["DriftWarning", "error_metrics", "measurement_error", "track_inliers",
           "track_threshold_px", "MIN_TRACK_POINTS", "drift_check"]

MIN_TRACK_POINTS = 12
"""Fewest sun positions a calibration accepts (below it the 8-parameter stage 1 of section
3.5.2 is barely determined)."""


def track_threshold_px(image_size: tuple[int, int]) -> float:
    """Largest distance [px] of a detection from the smooth daily track before it counts as a
    false sun (bright saturated cloud): 2 px, or 0.4 % of the image size for large images
    (8 px at 2048 px), the spread of real sun-centre detections on clear days."""
    return max(2.0, 0.004 * max(int(v) for v in image_size))


class DriftWarning(UserWarning):
    """Residuals on recent clear days grew: the camera may have been moved."""


def error_metrics(dx: np.ndarray, dy: np.ndarray) -> dict[str, float]:
    """RMSE, MAE and STD of displacement vectors (eq. 3.25a-c) [px].

    Parameters
    ----------
    dx, dy : ndarray, shape (M,)
        Components of the displacement vectors dx_i between modelled and measured points.
    """
    dx = np.asarray(dx, float)
    dy = np.asarray(dy, float)
    ok = np.isfinite(dx) & np.isfinite(dy)
    dx, dy = dx[ok], dy[ok]
    if dx.size == 0:
        return {"rmse_px": math.nan, "mae_px": math.nan, "std_px": math.nan}
    d2 = dx * dx + dy * dy
    rmse = float(np.sqrt(d2.mean()))
    mae = float(np.sqrt(d2).mean())
    std = float(np.sqrt(((dx - dx.mean()) ** 2 + (dy - dy.mean()) ** 2).mean()))
    return {"rmse_px": rmse, "mae_px": mae, "std_px": std}


def measurement_error(x_px, y_px, hour_angle_deg, day_labels, *, order: int = 9
                      ) -> dict[str, float]:
    """Measurement error of a sun track from a per-day polynomial in hour angle (eq. 3.19).

    For each day a polynomial of ``order`` (9 in the seed) is fitted to x and to y as functions
    of the solar hour angle; the metrics of eq. 3.25 of the measured-minus-fitted displacements
    are returned as ``rmsd_m_px`` and ``std_m_px`` (Table 3.3). Days with fewer than
    ``order + 3`` points use a lower order.
    """
    x = np.asarray(x_px, float)
    y = np.asarray(y_px, float)
    h = np.asarray(hour_angle_deg, float)
    labels = np.asarray(day_labels)
    dx = np.full(x.shape, np.nan)
    dy = np.full(x.shape, np.nan)
    for lab in np.unique(labels):
        sel = labels == lab
        n = int(sel.sum())
        deg = min(order, n - 3)
        if deg < 1:
            continue
        px = np.polynomial.Polynomial.fit(h[sel], x[sel], deg)
        py = np.polynomial.Polynomial.fit(h[sel], y[sel], deg)
        dx[sel] = x[sel] - px(h[sel])
        dy[sel] = y[sel] - py(h[sel])
    m = error_metrics(dx, dy)
    return {"rmsd_m_px": m["rmse_px"], "std_m_px": m["std_px"]}


def track_inliers(x_px, y_px, hour_angle_deg, day_labels, *, threshold_px: float = 2.0,
                  order: int = 9, ransac_order: int = 3, n_iter: int = 300,
                  seed: int = 0, noise_sigmas: float | None = 3.0,
                  min_threshold_px: float = 1.0) -> np.ndarray:
    """Sun detections that lie on a smooth daily track (rejects false suns before a fit).

    The sun's image moves smoothly with the hour angle, which the seed exploits for the
    measurement error (eq. 3.19, a 9th-order polynomial per day). Detections of bright cloud
    mistaken for the sun do not follow that curve, and they come in runs, so a least-squares
    fit is pulled toward them. Per day, a RANSAC search (Fischler and Bolles 1981) over
    polynomials of ``ransac_order`` in hour angle fitted to random minimal subsets finds the
    largest set within ``threshold_px``; that set is refitted with up to ``order`` (9, as in
    eq. 3.19) and the inliers recomputed over all the day's points, twice.

    ``threshold_px`` is a cap: a sun veiled by thin cloud still passes the detector's tests,
    but its glare region pulls the centroid a few pixels off the sun, so the kept points are
    then narrowed to ``noise_sigmas`` times the noise of the day's kept points (estimated as
    their median distance from the track / 1.1774, the median distance of a 2-D Gaussian of
    unit standard deviation per axis), no tighter than ``min_threshold_px``, and refitted
    twice more. On the twin's 1748 px window (``bench/nightly.py --hours 4 --size 1748``,
    against the true sun pixel) the 7 px cap alone kept 62 of 99 detections of usi1 at 2.72 px
    RMS error, narrowed 49 at 1.39 px (docs/CALIBRATION.md, "Track screening").

    Parameters
    ----------
    x_px, y_px : array_like (n,) [px]
    hour_angle_deg : array_like (n,) [deg]
    day_labels : array_like (n,)
        One label per local day (tracks of different days are fitted separately).
    threshold_px : float [px]
        Largest distance of an inlier from the track.
    order, ransac_order : int
        Polynomial orders of the refit and of the RANSAC hypotheses.
    n_iter : int
        RANSAC hypotheses per day.
    seed : int
        Random seed (the result is deterministic for a given input).
    noise_sigmas : float or None
        Inliers are narrowed to this many noise standard deviations (None: the cap only).
    min_threshold_px : float [px]
        The narrowed threshold's floor.

    Returns
    -------
    ndarray (n,) bool
        True for detections kept. Days with fewer than ``ransac_order + 3`` points are kept whole.

    References
    ----------
    Fischler, M. A. and Bolles, R. C. (1981). Random sample consensus. Commun. ACM 24, 381-395.
    doi:10.1145/358669.358692
    """
    x = np.asarray(x_px, float)
    y = np.asarray(y_px, float)
    h = np.asarray(hour_angle_deg, float)
    labels = np.asarray(day_labels)
    keep = np.isfinite(x) & np.isfinite(y) & np.isfinite(h)
    rng = np.random.default_rng(seed)
    for lab in np.unique(labels):
        idx = np.flatnonzero((labels == lab) & keep)
        n = idx.size
        if n < ransac_order + 3:
            continue
        hd, xd, yd = h[idx], x[idx], y[idx]
        lo, hi = hd.min(), hd.max()
        u = (hd - lo) / max(hi - lo, 1e-9) * 2 - 1  # well-conditioned abscissa
        V = np.polynomial.chebyshev.chebvander(u, ransac_order)
        best = np.zeros(n, bool)
        for _ in range(n_iter):
            sub = rng.choice(n, ransac_order + 1, replace=False)
            try:
                cx = np.linalg.solve(V[sub], xd[sub])
                cy = np.linalg.solve(V[sub], yd[sub])
            except np.linalg.LinAlgError:
                continue
            inl = np.hypot(V @ cx - xd, V @ cy - yd) <= threshold_px
            if inl.sum() > best.sum():
                best = inl
        best, dist = _refit(u, xd, yd, best, threshold_px, order)
        if noise_sigmas is not None and dist is not None and best.sum() >= ransac_order + 3:
            sigma = float(np.median(dist[best])) / 1.1774
            thr = min(float(threshold_px), max(float(min_threshold_px), noise_sigmas * sigma))
            if thr < threshold_px:
                narrowed, _ = _refit(u, xd, yd, dist <= thr, thr, order)
                if narrowed.sum() >= ransac_order + 3:
                    best = narrowed
        keep[idx] = best
    return keep


def _refit(u: np.ndarray, xd: np.ndarray, yd: np.ndarray, best: np.ndarray, threshold_px: float,
           order: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Twice: the track refitted (Chebyshev, up to ``order``) to the points in ``best`` and the
    inliers recomputed over all points; returns them and every point's distance from the last
    fit (None when there were too few points to fit)."""
    dist = None
    for _ in range(2):
        m = int(best.sum())
        deg = min(order, m - 3)
        if deg < 1:
            break
        Vd = np.polynomial.chebyshev.chebvander(u, deg)
        cx, *_ = np.linalg.lstsq(Vd[best], xd[best], rcond=None)
        cy, *_ = np.linalg.lstsq(Vd[best], yd[best], rcond=None)
        dist = np.hypot(Vd @ cx - xd, Vd @ cy - yd)
        best = dist <= threshold_px
    return best, dist


def daily_track_inliers(x_px, y_px, times, longitude: float, image_size: tuple[int, int], *,
                        threshold_px: float | None = None) -> np.ndarray:
    """:func:`track_inliers` of detections at UTC ``times``, per solar day at ``longitude``
    [deg east], within ``threshold_px`` (default :func:`track_threshold_px` of ``image_size``
    (width, height) [px]) of the day's smooth track: the screening a fit and a drift check
    apply before they use sun detections. Returns a bool mask (n,)."""
    from skycast.camera.solar import solar_day_labels, solar_hour_angle

    thr = track_threshold_px(image_size) if threshold_px is None else threshold_px
    return track_inliers(x_px, y_px, solar_hour_angle(times, longitude),
                         solar_day_labels(times, longitude), threshold_px=thr)


def drift_check(model: CameraModel, x_px, y_px, zenith_deg, azimuth_deg, day_labels, *,
                reference_rmse_px: float, factor: float = 2.0, min_excess_px: float = 0.5,
                warn: bool = True) -> dict[str, Any]:
    """Residuals of a stored calibration on recent clear days; flag a moved camera.

    For each day the RMSE (eq. 3.25a) of the model's sun pixels against the detections is
    computed. A day is flagged when its RMSE exceeds ``factor * reference_rmse_px`` and the
    reference by at least ``min_excess_px``; a :class:`DriftWarning` is issued when the most
    recent day is flagged.

    Returns
    -------
    dict
        ``days`` (label -> rmse_px), ``flagged`` (labels) and ``drift`` (bool).
    """
    x = np.asarray(x_px, float)
    y = np.asarray(y_px, float)
    px, py = model.project(np.asarray(zenith_deg, float), np.asarray(azimuth_deg, float))
    labels = np.asarray(day_labels)
    days: dict[str, float] = {}
    order = []
    for lab in labels:
        if lab not in order:
            order.append(lab)
    for lab in order:
        sel = labels == lab
        days[str(lab)] = error_metrics(px[sel] - x[sel], py[sel] - y[sel])["rmse_px"]
    lim = max(factor * reference_rmse_px, reference_rmse_px + min_excess_px)
    flagged = [d for d, v in days.items() if not (v <= lim)]
    drift = bool(order) and str(order[-1]) in flagged
    if drift and warn:
        warnings.warn(
            f"calibration drift: RMSE {days[str(order[-1])]:.2f} px on {order[-1]} exceeds "
            f"{lim:.2f} px (reference {reference_rmse_px:.2f} px); was the camera moved?",
            DriftWarning, stacklevel=2)
    return {"days": days, "flagged": flagged, "drift": drift, "limit_px": lim}

