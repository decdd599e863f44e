"""Camera response recovery and radiance merge for non-linear 8-bit brackets (Debevec-Malik 1997).

JPEG exposures are not linear in radiance: the camera applies a tone curve. The seed's HDR
composite (sec. 2.5.5) assumes a linear response, so for 8-bit JPEG brackets (e.g. the WAHRSIS
imagers) the response is recovered first, with the method the seed cites for HDR imaging
(Debevec and Malik 1997), and the exposures are then merged in radiance.

With pixel values :math:`Z_{ij}` (pixel i, exposure j), exposure times :math:`\\Delta t_j` and
the log inverse response :math:`g(Z) = \\ln f^{-1}(Z) = \\ln E_i + \\ln \\Delta t_j`,
:func:`recover_response` minimises (Debevec and Malik 1997, eq. 3)

.. math:: \\sum_{i,j} \\{w(Z_{ij}) [g(Z_{ij}) - \\ln E_i - \\ln \\Delta t_j]\\}^2
          + \\lambda \\sum_{z=1}^{254} [w(z)\\, g''(z)]^2

with the hat weight :math:`w`, the constraint :math:`g(128) = 0`, separately for each colour
channel. :func:`merge_radiance` then forms :math:`\\ln E_i = \\sum_j w(Z_{ij}) (g(Z_{ij}) -
\\ln \\Delta t_j) / \\sum_j w(Z_{ij})` (their eq. 6).

The radiance is relative: 1 is the radiance that gives pixel value 128 in a 1 s exposure, per
channel, so the camera's white balance is kept.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import sparse

from skycast.errors import BadInputError
from skycast.imaging._checks import check_exposure_times, check_ldr_bracket, check_window

__all__ = ["hat_weights", "sample_pixels", "recover_response", "merge_radiance"]

N_LEVELS = 256
_MID = 128


def hat_weights(window: Sequence[float] = (0.0, 1.0)) -> np.ndarray:
    """Debevec-Malik hat weights over codes 0..255, zero outside ``window`` (fractions of 255).

    ``w(z) = z - zmin`` for ``z <= (zmin + zmax) / 2`` and ``zmax - z`` above, with
    ``zmin = low * 255`` and ``zmax = high * 255``; the default window gives w(0) = w(255) = 0.

    Returns
    -------
    (256,) float64
    """
    lo, hi = check_window(window, source="window")
    zmin, zmax = lo * 255.0, hi * 255.0
    z = np.arange(N_LEVELS, dtype=np.float64)
    mid = 0.5 * (zmin + zmax)
    w = np.where(z <= mid, z - zmin, zmax - z)
    return np.clip(w, 0.0, None)


def sample_pixels(images, *, n_samples: int = 256, seed: int = 0) -> np.ndarray:
    """Choose pixel positions for the response fit, per channel, spread over pixel values.

    Pixels are stratified by their value in the middle exposure (up to an equal number per
    value), so that bright and dark parts of the curve are both constrained, as Debevec and
    Malik advise; positions are drawn with a seeded generator, so the choice is reproducible.

    Parameters
    ----------
    images : (n, H, W, 3) uint8
    n_samples : number of pixels per channel; Debevec and Malik need
        ``n_samples * (n - 1) > 255``
    seed : random seed

    Returns
    -------
    (3, n_samples) int64 flat pixel indices into an (H, W) image.
    """
    imgs = check_ldr_bracket(images)
    n, h, w, _ = imgs.shape
    if n_samples < 1 or n_samples > h * w:
        raise BadInputError("sample_pixels", f"n_samples {n_samples} not in 1..{h * w}")
    rng = np.random.default_rng(seed)
    mid = imgs[n // 2]
    out = np.empty((3, n_samples), np.int64)
    for c in range(3):
        z = mid[..., c].ravel()
        # skip pixels saturated or black in every exposure: they say nothing about g
        informative = np.any((imgs[..., c] > 0) & (imgs[..., c] < 255), axis=0).ravel()
        cand = np.flatnonzero(informative)
        if cand.size < n_samples:
            cand = np.arange(h * w)
        zc = z[cand]
        order = rng.permutation(cand.size)
        cand, zc = cand[order], zc[order]
        # round-robin over values: rank of each pixel within its value class
        sort = np.argsort(zc, kind="stable")
        zs = zc[sort]
        first = np.searchsorted(zs, zs, side="left")
        rank = np.arange(zs.size) - first
        pick = np.lexsort((zs, rank))[:n_samples]
        out[c] = cand[sort[pick]]
    return out


def _solve_channel(z: np.ndarray, log_t: np.ndarray, w: np.ndarray, smoothness: float) -> np.ndarray:
    """Debevec-Malik gsolve for one channel: z (N, P) uint8 -> g (256,).

    The sparse least-squares system of the paper's gsolve is solved through its normal
    equations (unknowns: 256 values of g and N log radiances), with a 1e-9 ridge so that a
    sample pixel without any weighted observation cannot make the system singular.
    """
    n_pix, n_exp = z.shape
    n_unk = N_LEVELS + n_pix
    zz = z.ravel().astype(np.intp)
    ii = np.repeat(np.arange(n_pix), n_exp)
    jj = np.tile(np.arange(n_exp), n_pix)
    wij = w[zz]
    n_data = zz.size
    lam = float(smoothness)  # multiplies the rows, as in the paper's gsolve and in OpenCV
    zs = np.arange(1, N_LEVELS - 1)
    rows = np.concatenate([
        np.arange(n_data), np.arange(n_data),  # data rows: g(Z) - ln E
        [n_data],  # g(128) = 0
        np.repeat(n_data + 1 + np.arange(zs.size), 3),  # smoothness rows
    ])
    cols = np.concatenate([
        zz, N_LEVELS + ii, [_MID], np.stack([zs - 1, zs, zs + 1], axis=1).ravel(),
    ])
    vals = np.concatenate([
        wij, -wij, [1.0],
        (lam * w[zs][:, None] * np.array([1.0, -2.0, 1.0])[None]).ravel(),
    ])
    n_rows = n_data + 1 + zs.size
    a = sparse.csr_matrix((vals, (rows, cols)), shape=(n_rows, n_unk))
    b = np.zeros(n_rows)
    b[:n_data] = wij * log_t[jj]
    ata = (a.T @ a).toarray()
    ata[np.diag_indices(n_unk)] += 1e-9
    sol = np.linalg.solve(ata, a.T @ b)
    return sol[:N_LEVELS] - sol[_MID]  # the ridge leaves g(128) ~1e-6 off zero: make it exact


def recover_response(
    images,
    exposure_times_s,
    *,
    smoothness: float = 10.0,
    n_samples: int = 256,
    window: Sequence[float] = (0.0, 1.0),
    seed: int = 0,
) -> np.ndarray:
    """Log inverse camera response g(Z) of an 8-bit bracket (Debevec and Malik 1997).

    Parameters
    ----------
    images : (n, H, W, 3) uint8 or a list of (H, W, 3) uint8, RGB, shortest exposure first
    exposure_times_s : n strictly increasing exposure times [s]
    smoothness : lambda of Debevec and Malik's gsolve (and of ``cv2.createCalibrateDebevec``):
        the factor on the weighted second-difference rows, so its square weighs the curvature
        against the squared data residuals
    n_samples : pixels per channel used in the fit
    window : fractions of 255 outside which the hat weight is zero
    seed : seed of the pixel sampling

    Returns
    -------
    (256, 3) float64: g[z, c] = ln(E * dt) for code z of channel c, with g[128, c] = 0.

    Raises
    ------
    BadInputError
        On shape, dtype or exposure-time problems, or fewer than two exposures.

    References
    ----------
    Debevec, P. E. and Malik, J. (1997), Recovering high dynamic range radiance maps from
    photographs, Proc. SIGGRAPH 97, 369-378, doi:10.1145/258734.258884.
    """
    imgs = check_ldr_bracket(images)
    t = check_exposure_times(exposure_times_s, imgs.shape[0])
    if imgs.shape[0] < 2:
        raise BadInputError("bracket", "recovering a camera response needs at least two exposures")
    if smoothness <= 0:
        raise BadInputError("smoothness", f"must be positive, got {smoothness}")
    w = hat_weights(window)
    idx = sample_pixels(imgs, n_samples=n_samples, seed=seed)
    flat = imgs.reshape(imgs.shape[0], -1, 3)
    g = np.empty((N_LEVELS, 3))
    for c in range(3):
        z = flat[:, idx[c], c].T  # (N, P)
        g[:, c] = _solve_channel(z, np.log(t), w, smoothness)
    return g


def merge_radiance(
    images, exposure_times_s, g, *, window: Sequence[float] = (0.0, 1.0)
) -> np.ndarray:
    """Merge an 8-bit bracket into relative radiance with a known response (Debevec-Malik eq. 6).

    Parameters
    ----------
    images : (n, H, W, 3) uint8 or list of (H, W, 3) uint8, RGB, shortest exposure first
    exposure_times_s : n strictly increasing exposure times [s]
    g : (256, 3) log inverse response from :func:`recover_response` (or (256,) for all channels)
    window : fractions of 255 outside which the hat weight is zero

    Returns
    -------
    (H, W, 3) float32 relative radiance [1] (E = 1 gives code 128 in a 1 s exposure).

    Notes
    -----
    Where a channel has zero total weight (every exposure at or beyond the window's limits),
    the value comes from one exposure alone, flagged by nothing but documented here:

    * the longest exposure whose code is below the window's upper limit (a dark pixel), or
    * if every exposure is at or above the upper limit (the saturated sun), the *shortest*
      exposure: ``exp(g(Z) - ln dt_min)``, a finite lower bound and the largest radiance the
      bracket can express, so the sun stays the brightest region.
    """
    imgs = check_ldr_bracket(images)
    t = check_exposure_times(exposure_times_s, imgs.shape[0])
    gg = np.asarray(g, dtype=np.float64)
    if gg.shape == (N_LEVELS,):
        gg = np.repeat(gg[:, None], 3, axis=1)
    if gg.shape != (N_LEVELS, 3) or not np.all(np.isfinite(gg)):
        raise BadInputError("response", f"g must be a finite (256, 3) array, got shape {gg.shape}")
    lo, hi = check_window(window, source="window")
    zmax = hi * 255.0
    w = hat_weights(window).astype(np.float32)
    log_t = np.log(t)
    n, h, wd, _ = imgs.shape
    out = np.empty((h, wd, 3), np.float32)
    for c in range(3):
        num = np.zeros((h, wd), np.float32)
        den = np.zeros((h, wd), np.float32)
        fb = np.empty((h, wd), np.float32)
        for j in range(n):
            z = imgs[j, :, :, c]
            lut_v = (gg[:, c] - log_t[j]).astype(np.float32)
            v = lut_v[z]
            wz = w[z]
            num += wz * v
            den += wz
            if j == 0:
                fb[:] = v
            np.copyto(fb, v, where=z < zmax)
        with np.errstate(invalid="ignore", divide="ignore"):
            log_e = np.where(den > 0, num / np.where(den > 0, den, 1), fb)
        out[..., c] = np.exp(log_e)
    return out
