"""The least-squares problem of the sun-based camera calibration (seed section 3.5.2), fitted by
:func:`skycast.camera.calibrate.calibrate`.

:class:`_Problem` holds the sun directions and measured sun pixels of one fit and gives, for a
parameter vector ``beta = (alpha_x, alpha_y, s, x0, y0, w, k2..k9, p1..p4)`` (stage 1: the
first 8; stage 2: + k; stage 3: + p; ``w`` a rotation vector perturbing the initial pose
``R0``), the model's sun pixels (eqs. 3.4-3.12), the residuals with the constraints of section
3.5.2 as penalty residuals (orthogonality of the residual polynomial to g_o, circularity of the
theta_max ellipse, monotonicity of r_hat, and a weak ridge on p3, p4), their analytic Jacobian
and the fitted :class:`~skycast.camera.model.CameraModel`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from skycast.camera.model import N_DECENTER, N_RADIAL, CameraModel
from skycast.geometry.distortion import decentering, decentering_profile
from skycast.geometry.projections import g_derivative, g_forward
from skycast.geometry.rotations import rotvec_to_matrix

_MIRROR = np.diag([1.0, -1.0, 1.0])  # y -> -y: the frame of a mirror image


@dataclasses.dataclass
class _Problem:
    """One fit's data and weights; model, residuals and Jacobian in ``beta`` (module docstring)."""

    D: np.ndarray  # (n, 3) ENU sun directions
    x: np.ndarray
    y: np.ndarray
    projection: str
    mirrored: bool
    R0: np.ndarray  # proper rotation around which w is a local perturbation
    theta_max: float
    orth_I: np.ndarray  # integrals of g_o * theta^n, n = 2..9
    weights: dict[str, float]

    def unpack(self, beta: np.ndarray):
        ax, ay, s, x0, y0 = beta[:5]
        w = beta[5:8]
        k = beta[8:8 + N_RADIAL] if beta.size > 8 else np.zeros(N_RADIAL)
        p = beta[16:20] if beta.size > 16 else np.zeros(N_DECENTER)
        return ax, ay, s, x0, y0, w, k, p

    def rotation(self, w: np.ndarray) -> np.ndarray:
        R = rotvec_to_matrix(w) @ self.R0
        return _MIRROR @ R if self.mirrored else R

    def predict(self, beta: np.ndarray, D: np.ndarray | None = None):
        ax, ay, s, x0, y0, w, k, p = self.unpack(beta)
        Xc = (self.D if D is None else D) @ self.rotation(w).T
        rho = np.hypot(Xc[:, 0], Xc[:, 1])
        theta = np.arctan2(rho, Xc[:, 2])
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.where(rho > 0, Xc[:, 0] / rho, 1.0)
            sn = np.where(rho > 0, Xc[:, 1] / rho, 0.0)
        r = g_forward(theta, self.projection)
        if beta.size > 8:
            r = r + theta * theta * np.polynomial.polynomial.polyval(theta, k)
        xh, yh = r * c, r * sn
        if beta.size > 16:
            dx, dy = decentering(r, c, sn, p)
            xh, yh = xh + dx, yh + dy
        return ax * xh + s * yh + x0, ay * yh + y0

    def __post_init__(self) -> None:
        th = np.linspace(0.0, self.theta_max, 46)
        n_ = np.arange(2, 2 + N_RADIAL)
        self._mono_gd = g_derivative(th, self.projection)
        self._mono_T = n_[None, :] * th[:, None] ** (n_ - 1)[None, :]  # d r_hat/d theta / d k
        ph = np.linspace(-np.pi, np.pi, 24, endpoint=False)
        self._cc, self._cs = np.cos(ph), np.sin(ph)
        self._gmax = float(g_forward(np.array(self.theta_max), self.projection))
        self._tmax_n = self.theta_max ** n_

    def _penalties(self, beta: np.ndarray, with_jac: bool):
        """Constraint residuals of section 3.5.2 and (optionally) their Jacobian."""
        ax, ay, s, x0, y0, w, k, p = self.unpack(beta)
        npar = beta.size
        n = self.x.size
        rows, jrows = [], []
        alpha = 0.5 * (ax + ay)
        if npar > 8:
            # orthogonality of the residual polynomial to g_o over [0, theta_max]
            wo = self.weights["orthogonality"] * math.sqrt(n)
            ik = float(self.orth_I @ k)
            rows.append(np.array([wo * alpha * ik]))
            if with_jac:
                j = np.zeros((1, npar))
                j[0, 0] = j[0, 1] = 0.5 * wo * ik
                j[0, 8:16] = wo * alpha * self.orth_I
                jrows.append(j)
            # monotonicity: d r_hat / d theta >= 0
            wm = self.weights["monotonicity"] * math.sqrt(n / self._mono_gd.size)
            dr = self._mono_gd + self._mono_T @ k
            neg = dr < 0
            rows.append(wm * alpha * np.where(neg, dr, 0.0))
            if with_jac:
                j = np.zeros((dr.size, npar))
                j[:, 0] = j[:, 1] = 0.5 * wm * np.where(neg, dr, 0.0)
                j[:, 8:16] = wm * alpha * np.where(neg[:, None], self._mono_T, 0.0)
                jrows.append(j)
        # circularity of the theta_max ellipse around the principal point: the affine image
        # (K, eq. 3.4) of the ring r_hat(theta_max); decentering is left out, it is not part
        # of the ellipse (section 3.5.2: the constraint targets a falsely large skew)
        wc = self.weights["circularity"] * math.sqrt(n / self._cc.size)
        rm = self._gmax + (float(self._tmax_n @ k) if npar > 8 else 0.0)
        c, sn = self._cc, self._cs
        xh, yh = rm * c, rm * sn
        u, v = ax * xh + s * yh, ay * yh
        rad = np.hypot(u, v)
        rows.append(wc * (rad - rad.mean()))
        if with_jac:
            j = np.zeros((rad.size, npar))
            j[:, 0] = u * xh / rad
            j[:, 1] = v * yh / rad
            j[:, 2] = u * yh / rad
            if npar > 8:
                d_rad = (u * (ax * c + s * sn) + v * ay * sn) / rad
                j[:, 8:16] = d_rad[:, None] * self._tmax_n[None, :]
            j = wc * (j - j.mean(axis=0))
            jrows.append(j)
        if npar > 16:
            # p3, p4 are ratios of profile coefficients (J_m / J_1) and are not identified
            # when p1 = p2 = 0: a weak ridge keeps them bounded
            wr = self.weights["decenter_ridge"] * math.sqrt(n)
            rows.append(wr * p[2:4])
            if with_jac:
                j = np.zeros((2, npar))
                j[0, 18], j[1, 19] = wr, wr
                jrows.append(j)
        res = np.concatenate(rows)
        return (res, np.vstack(jrows)) if with_jac else res

    def penalties(self, beta: np.ndarray) -> np.ndarray:
        return self._penalties(beta, False)

    def jacobian(self, beta: np.ndarray) -> np.ndarray:
        """Analytic Jacobian of the residuals (chain rule through eqs. 3.4-3.12)."""
        ax, ay, s, x0, y0, w, k, p = self.unpack(beta)
        npar = beta.size
        R = self.rotation(w)
        U = self.D @ (rotvec_to_matrix(w) @ self.R0).T  # proper-frame vectors u
        Xc = U @ _MIRROR.T if self.mirrored else U
        X, Y, Z = Xc[:, 0], Xc[:, 1], Xc[:, 2]
        rho = np.maximum(np.hypot(X, Y), 1e-12)
        theta = np.arctan2(rho, Z)
        c, sn = X / rho, Y / rho
        r = g_forward(theta, self.projection)
        drdt = g_derivative(theta, self.projection)
        n_ = np.arange(2, 2 + N_RADIAL)
        if npar > 8:
            r = r + theta * theta * np.polynomial.polynomial.polyval(theta, k)
            drdt = drdt + theta * np.polynomial.polynomial.polyval(theta, n_ * k)
        if npar > 16:
            r2 = r * r
            prof, dprof = decentering_profile(r, p)
            A = p[0] * (1.0 + 2.0 * c * c) + 2.0 * p[1] * sn * c
            B = 2.0 * p[0] * sn * c + p[1] * (1.0 + 2.0 * sn * sn)
            dA_dc, dA_ds = 4.0 * p[0] * c + 2.0 * p[1] * sn, 2.0 * p[1] * c
            dB_dc, dB_ds = 2.0 * p[0] * sn, 2.0 * p[0] * c + 4.0 * p[1] * sn
        else:
            r2 = r * r
            prof = dprof = A = B = dA_dc = dA_ds = dB_dc = dB_ds = np.zeros_like(r)
        xh = r * c + prof * A
        yh = r * sn + prof * B
        # partials of (xh, yh) w.r.t. theta, c, s
        xt = drdt * (c + dprof * A)
        yt = drdt * (sn + dprof * B)
        xc_, xs_ = r + prof * dA_dc, prof * dA_ds
        yc_, ys_ = prof * dB_dc, r + prof * dB_ds
        # theta, c, s w.r.t. camera vector (|Xc| = 1)
        r3 = rho**3
        dth = np.stack([X * Z / rho, Y * Z / rho, -rho], axis=1)
        dc = np.stack([Y * Y / r3, -X * Y / r3, np.zeros_like(X)], axis=1)
        ds = np.stack([-X * Y / r3, X * X / r3, np.zeros_like(X)], axis=1)
        dxh_dX = xt[:, None] * dth + xc_[:, None] * dc + xs_[:, None] * ds
        dyh_dX = yt[:, None] * dth + yc_[:, None] * dc + ys_[:, None] * ds
        # camera vector w.r.t. w: dXc = M (-[u]x) J_l(w) dw
        th = float(np.sqrt(w @ w))
        Wx = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        if th < 1e-8:
            Jl = np.eye(3) + 0.5 * Wx
        else:
            Jl = (np.eye(3) + (1.0 - math.cos(th)) / th**2 * Wx
                  + (th - math.sin(th)) / th**3 * (Wx @ Wx))
        ux, uy, uz = U[:, 0], U[:, 1], U[:, 2]
        zero = np.zeros_like(ux)
        negux = -np.stack([np.stack([zero, -uz, uy], 1), np.stack([uz, zero, -ux], 1),
                           np.stack([-uy, ux, zero], 1)], 1)  # (n, 3, 3) = -[u]x
        dXc_dw = negux @ Jl
        if self.mirrored:
            dXc_dw = _MIRROR @ dXc_dw
        dxh_dw = np.einsum("ni,nij->nj", dxh_dX, dXc_dw)
        dyh_dw = np.einsum("ni,nij->nj", dyh_dX, dXc_dw)
        n = X.size
        J = np.zeros((2 * n, npar))
        Jx, Jy = J[:n], J[n:]
        Jx[:, 0], Jx[:, 2], Jx[:, 3] = xh, yh, 1.0
        Jy[:, 1], Jy[:, 4] = yh, 1.0
        Jx[:, 5:8] = ax * dxh_dw + s * dyh_dw
        Jy[:, 5:8] = ay * dyh_dw
        if npar > 8:
            tn = theta[:, None] ** n_[None, :]
            dxk = tn * (c + dprof * A)[:, None]
            dyk = tn * (sn + dprof * B)[:, None]
            Jx[:, 8:16] = ax * dxk + s * dyk
            Jy[:, 8:16] = ay * dyk
        if npar > 16:
            cols_x = [r2 * (1 + 2 * c * c) * (1 + p[2] * r2 + p[3] * r2 * r2),
                      r2 * 2 * sn * c * (1 + p[2] * r2 + p[3] * r2 * r2),
                      r2 * r2 * A, r2**3 * A]
            cols_y = [r2 * 2 * sn * c * (1 + p[2] * r2 + p[3] * r2 * r2),
                      r2 * (1 + 2 * sn * sn) * (1 + p[2] * r2 + p[3] * r2 * r2),
                      r2 * r2 * B, r2**3 * B]
            for j in range(4):
                Jx[:, 16 + j] = ax * cols_x[j] + s * cols_y[j]
                Jy[:, 16 + j] = ay * cols_y[j]
        del R
        _, Jp = self._penalties(beta, True)
        return np.vstack([J, Jp])

    def residuals(self, beta: np.ndarray) -> np.ndarray:
        px, py = self.predict(beta)
        return np.concatenate([px - self.x, py - self.y, self.penalties(beta)])

    def model(self, beta: np.ndarray, image_size, fov_deg: float) -> CameraModel:
        ax, ay, s, x0, y0, w, k, p = self.unpack(beta)
        return CameraModel.from_matrix(
            self.rotation(w), projection=self.projection, image_size=tuple(image_size),
            alpha_x_px=float(ax), alpha_y_px=float(ay), skew=float(s), x0_px=float(x0),
            y0_px=float(y0), k=tuple(float(v) for v in k) if beta.size > 8 else (),
            p=tuple(float(v) for v in p) if beta.size > 16 else (), fov_deg=fov_deg)


def _orth_integrals(projection: str, theta_max: float) -> np.ndarray:
    """Integrals of g_o(theta) theta^n over [0, theta_max], n = 2..9: the orthogonality
    constraint of section 3.5.2 in the coefficients k."""
    th = np.linspace(0.0, theta_max, 2001)
    g = g_forward(th, projection)
    return np.array([np.trapezoid(g * th**n, th) for n in range(2, 2 + N_RADIAL)])

