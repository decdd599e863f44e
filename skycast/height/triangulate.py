"""Triangulation of matched rays to cloud points (seed section 5.3.6 and chapter 1).

- :func:`midpoint`: the mid-point of the shortest segment between two rays, with the segment
  length (the ray distance) as a quality measure; matches whose rays pass further apart than a
  threshold are rejected (as in Savoy et al. 2017, 100 m).
- :func:`optimal_correction`: the optimal (maximum-likelihood for Gaussian image noise)
  correction of a correspondence onto the epipolar constraint, Hartley and Sturm (1997),
  Hartley and Zisserman (2004) Algorithm 12.1: the roots of a degree-6 polynomial, solved for all
  points at once as eigenvalues of companion matrices.
- :func:`triangulate_pair`: corrected points -> rays -> their intersection (the rays of a
  corrected correspondence meet, so the mid-point is the exact intersection).

References
----------
Hartley, R. I., Sturm, P. (1997). Triangulation. Computer Vision and Image Understanding 68(2),
146-157. doi:10.1006/cviu.1997.0547
Hartley, R., Zisserman, A. (2004). Multiple View Geometry in Computer Vision, 2nd ed., section
12.5. doi:10.1017/CBO9780511811685
Savoy, F. M., Dev, S., Lee, Y. H., Winkler, S. (2017). Stereographic cloud base reconstruction
using high-resolution whole sky imagers. Proc. IEEE ICIP, 141-145. doi:10.1109/ICIP.2017.8296259
"""

from __future__ import annotations

import numpy as np

from skycast.height.rectify import RectifiedPair, pixel_directions

__all__ = ["midpoint", "optimal_correction", "triangulate_pair", "TRIANGULATIONS"]

TRIANGULATIONS = ("optimal", "midpoint")


def midpoint(c1, d1: np.ndarray, c2, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mid-points (n, 3) and lengths (n,) of the shortest segments between rays.

    Parameters
    ----------
    c1, c2 : (3,) or (n, 3) ray origins [m ENU]
    d1, d2 : (n, 3) directions (any length)

    Returns
    -------
    points : ndarray (n, 3) [m]; NaN for parallel rays or a meeting point behind a camera
    distance : ndarray (n,) [m]
    """
    c1 = np.asarray(c1, float)
    c2 = np.asarray(c2, float)
    d1 = d1 / np.linalg.norm(d1, axis=-1, keepdims=True)
    d2 = d2 / np.linalg.norm(d2, axis=-1, keepdims=True)
    w0 = np.broadcast_to(c1 - c2, d1.shape)
    b = np.einsum("ij,ij->i", d1, d2)
    dd = np.einsum("ij,ij->i", d1, w0)
    ee = np.einsum("ij,ij->i", d2, w0)
    den = 1.0 - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (b * ee - dd) / den
        t = (ee - b * dd) / den
        p1 = c1 + s[:, None] * d1
        p2 = c2 + t[:, None] * d2
        ok = (den > 1e-14) & (s > 0) & (t > 0)
    pts = np.where(ok[:, None], 0.5 * (p1 + p2), np.nan)
    dist = np.where(ok, np.linalg.norm(p1 - p2, axis=-1), np.nan)
    return pts, dist


def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise product of polynomials (coefficients lowest order first), (n, p) x (n, q)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def optimal_correction(x1: np.ndarray, x2: np.ndarray, F: np.ndarray, *, tol: float = 1e-9
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Hartley-Sturm optimal correction of correspondences onto ``x2^T F x1 = 0``.

    Parameters
    ----------
    x1, x2 : ndarray (n, 2) pixels (x, y) of image 1 and image 2
    F : (3, 3) fundamental matrix
    tol : float
        Points whose algebraic epipolar residual (for unit-norm lines) is below ``tol`` pixels
        already satisfy the constraint and are returned unchanged.

    Returns
    -------
    x1c, x2c : ndarray (n, 2), the closest points (in the sum of squared image distances) that
        satisfy the epipolar constraint exactly.
    """
    x1 = np.asarray(x1, float)
    x2 = np.asarray(x2, float)
    n = x1.shape[0]
    h1 = np.c_[x1, np.ones(n)]
    h2 = np.c_[x2, np.ones(n)]
    lines = h1 @ F.T
    res = np.abs(np.einsum("ij,ij->i", h2, lines)) / np.hypot(lines[:, 0], lines[:, 1])
    todo = np.flatnonzero(res > tol)
    out1, out2 = x1.copy(), x2.copy()
    if todo.size == 0:
        return out1, out2
    p, q = x1[todo], x2[todo]
    m = todo.size
    T1 = np.zeros((m, 3, 3))
    T2 = np.zeros((m, 3, 3))
    for T, pt in ((T1, p), (T2, q)):
        T[:, 0, 0] = T[:, 1, 1] = T[:, 2, 2] = 1.0
        T[:, 0, 2] = -pt[:, 0]
        T[:, 1, 2] = -pt[:, 1]
    T1i = np.linalg.inv(T1)
    T2i = np.linalg.inv(T2)
    Fp = np.transpose(T2i, (0, 2, 1)) @ F @ T1i
    # epipoles: F e1 = 0, F^T e2 = 0
    _, _, vt = np.linalg.svd(Fp)
    e1 = vt[:, -1, :]
    _, _, vt2 = np.linalg.svd(np.transpose(Fp, (0, 2, 1)))
    e2 = vt2[:, -1, :]
    e1 = e1 / np.hypot(e1[:, 0], e1[:, 1])[:, None]
    e2 = e2 / np.hypot(e2[:, 0], e2[:, 1])[:, None]
    R1 = np.zeros((m, 3, 3))
    R2 = np.zeros((m, 3, 3))
    for R, e in ((R1, e1), (R2, e2)):
        R[:, 0, 0] = e[:, 0]
        R[:, 0, 1] = e[:, 1]
        R[:, 1, 0] = -e[:, 1]
        R[:, 1, 1] = e[:, 0]
        R[:, 2, 2] = 1.0
    Fpp = R2 @ Fp @ np.transpose(R1, (0, 2, 1))
    f, fp = e1[:, 2], e2[:, 2]
    a, b, c, d = Fpp[:, 1, 1], Fpp[:, 1, 2], Fpp[:, 2, 1], Fpp[:, 2, 2]
    # g(t) = t ((a t + b)^2 + f'^2 (c t + d)^2)^2 - (a d - b c)(1 + f^2 t^2)^2 (a t + b)(c t + d)
    atb = np.c_[b, a]
    ctd = np.c_[d, c]
    s2 = _polymul(atb, atb) + (fp * fp)[:, None] * _polymul(ctd, ctd)
    term1 = _polymul(np.c_[np.zeros(m), np.ones(m)], _polymul(s2, s2))
    one_f = np.c_[np.ones(m), np.zeros(m), f * f]
    term2 = (a * d - b * c)[:, None] * _polymul(_polymul(one_f, one_f), _polymul(atb, ctd))
    g = np.c_[term1, np.zeros(m)] - term2  # degree 6 (term1 has degree 5), lowest first
    scale = np.max(np.abs(g), axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    g = g / scale[:, None]
    lead = g[:, 6]
    lead = np.where(np.abs(lead) < 1e-12, 1e-12, lead)
    comp = np.zeros((m, 6, 6))
    comp[:, 1:, :-1] = np.eye(5)
    comp[:, :, -1] = -g[:, :6] / lead[:, None]
    roots = np.linalg.eigvals(comp)
    tr = np.real(roots)

    def cost(t):
        with np.errstate(divide="ignore", invalid="ignore"):
            return t * t / (1.0 + (f * f)[:, None] * t * t) + (c[:, None] * t + d[:, None]) ** 2 / (
                (a[:, None] * t + b[:, None]) ** 2
                + (fp * fp)[:, None] * (c[:, None] * t + d[:, None]) ** 2)

    costs = cost(tr)
    costs = np.where(np.isfinite(costs), costs, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        c_inf = np.where(f != 0, 1.0 / (f * f), np.inf) + c * c / (a * a + fp * fp * c * c)
    best = np.argmin(costs, axis=1)
    t = tr[np.arange(m), best]
    at_inf = c_inf < costs[np.arange(m), best]
    # lines through the closest points; closest point of line (l, m, n) to the origin
    l1 = np.stack([t * f, np.ones(m), -t], axis=1)
    l2 = np.stack([-fp * (c * t + d), a * t + b, c * t + d], axis=1)
    l1 = np.where(at_inf[:, None], np.stack([f, np.zeros(m), -np.ones(m)], axis=1), l1)
    l2 = np.where(at_inf[:, None], np.stack([-fp * c, a, c], axis=1), l2)

    def closest(line):
        lam, mu, nu = line[:, 0], line[:, 1], line[:, 2]
        return np.stack([-lam * nu, -mu * nu, lam * lam + mu * mu], axis=1)

    xh1 = closest(l1)
    xh2 = closest(l2)
    X1 = np.einsum("nij,nj->ni", T1i @ np.transpose(R1, (0, 2, 1)), xh1)
    X2 = np.einsum("nij,nj->ni", T2i @ np.transpose(R2, (0, 2, 1)), xh2)
    out1[todo] = X1[:, :2] / X1[:, 2:3]
    out2[todo] = X2[:, :2] / X2[:, 2:3]
    return out1, out2


def triangulate_pair(pair: RectifiedPair, x1: np.ndarray, x2: np.ndarray, *,
                     method: str = "optimal", max_ray_distance_m: float = 100.0
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cloud points (n, 3) [m ENU] of matched rectified pixels.

    Parameters
    ----------
    pair : RectifiedPair
    x1, x2 : ndarray (n, 2), (x = column, y = row) in rectified images 1 and 2
    method : ``"optimal"`` (Hartley-Sturm correction, then the rays' intersection) or
        ``"midpoint"`` (mid-point of the rays as measured)
    max_ray_distance_m : float
        Points whose rays pass further apart are rejected [m].

    Returns
    -------
    points : ndarray (n, 3), NaN where rejected
    ray_distance_m : ndarray (n,) of the measured rays
    ok : ndarray (n,) bool
    """
    if method not in TRIANGULATIONS:
        raise ValueError(f"triangulation must be one of {TRIANGULATIONS}, got {method!r}")
    c1, c2 = pair.centers
    d1 = pixel_directions(pair, 1, x1[:, 0], x1[:, 1])
    d2 = pixel_directions(pair, 2, x2[:, 0], x2[:, 1])
    pts, dist = midpoint(c1, d1, c2, d2)
    if method == "optimal":
        y1, y2 = optimal_correction(x1, x2, pair.F)
        moved = np.any(np.abs(y1 - x1) > 0, axis=1) | np.any(np.abs(y2 - x2) > 0, axis=1)
        if moved.any():
            e1 = pixel_directions(pair, 1, y1[moved, 0], y1[moved, 1])
            e2 = pixel_directions(pair, 2, y2[moved, 0], y2[moved, 1])
            pts[moved] = midpoint(c1, e1, c2, e2)[0]
    ok = np.all(np.isfinite(pts), axis=1) & (dist <= max_ray_distance_m)
    pts = np.where(ok[:, None], pts, np.nan)
    return pts, dist, ok
