"""The archive forecast's blend of the image forecast with the statistics-only predictors.

The archive forecast (``skycast forecast``) stores, per issue, horizon and target, the image
forecast (``kt``: the ray trace of seed chapter 6), the statistics-only predictor it falls back
to (``kt_statistics``: persistence relaxed toward the two-hour mean by the measured
autocorrelation, :func:`skycast.forecast.interface.forecast_statistics`) and the baselines;
:func:`blend_archive_kt` adds their blend, as the folder forecast does
(:func:`skycast.forecast.folder.blend_weights`)::

    k = k_p + a_2h (k_2h - k_p) + a_img (x_img - k_p)

with ``k_p`` persistence (the last 60 s), ``k_2h`` the two-hour mean and ``x_img`` the image
forecast; the weights, in [0, 1] with ``a_2h + a_img <= 1``, are fitted at each issue by ridge
least squares on the earlier forecasts whose outcome was measured by then, pooled over the
measured targets, weighted by the clear-sky GHI squared and shrunk toward the image forecast
alone (``a_img = 1``). The outcome of a forecast valid at ``v`` is the measured clear-sky index
of the last 60 s before the issue nearest ``v`` (``kt_measured_at_issue``, within
``match_s``), known from that issue on, so an issue's blend reads nothing measured after it.

References
----------
Urquhart, B. (2014), sections 6.2-6.4 and 7.3.4.
Clemen, R. T. (1989). Combining forecasts: a review and annotated bibliography.
International Journal of Forecasting 5(4), 559-583. doi:10.1016/0169-2070(89)90012-5
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError

__all__ = ["blend_archive_kt", "verified_outcomes"]


def verified_outcomes(kt_at_issue: np.ndarray, issue_ns: np.ndarray, horizons_s, *,
                      match_s: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    """The measured outcome of every forecast and when it was known (module docstring).

    Parameters
    ----------
    kt_at_issue : ndarray (p, T)
        Measured clear-sky index of the last 60 s before each issue [-].
    issue_ns : ndarray (p,)
        Issue times [ns], increasing.
    horizons_s : array_like (q,)

    Returns
    -------
    observed : ndarray (p, q, T)
        NaN where no issue lies within ``match_s`` of the valid time.
    known_ns : ndarray (p, q)
        The time of the issue whose measurement is the outcome (int64 max: none).
    """
    it = np.asarray(issue_ns, np.int64)
    k = np.asarray(kt_at_issue, float)
    h = np.rint(np.asarray(horizons_s, float) * 1e9).astype(np.int64)
    valid = it[:, None] + h[None, :]
    pos = np.clip(np.searchsorted(it, valid), 0, it.size - 1)
    pos2 = np.clip(pos - 1, 0, it.size - 1)
    near = np.where(np.abs(it[pos] - valid) <= np.abs(it[pos2] - valid), pos, pos2)
    close = np.abs(it[near] - valid) <= int(match_s * 1e9)
    obs = np.where(close[..., None], k[near], np.nan)
    known = np.where(close, it[near], np.iinfo(np.int64).max)
    return obs, known


def blend_archive_kt(kt_images: np.ndarray, kt_persistence: np.ndarray, kt_mean: np.ndarray,
                     kt_at_issue: np.ndarray, issue_ns: np.ndarray, horizons_s,
                     ghi_clear: np.ndarray, *, match_s: float = 15.0, window_s: float = 10800.0,
                     min_pairs: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """The blend (p, q, T) and its weights (p, q, 2) ``[a_2h, a_img]`` (module docstring).

    Parameters
    ----------
    kt_images, kt_persistence, kt_mean : ndarray (p, q, T)
        The image forecast, persistence and the two-hour mean clear-sky index [-].
    kt_at_issue : ndarray (p, T)
        Measured clear-sky index at each issue (:func:`verified_outcomes`).
    issue_ns : ndarray (p,)
    horizons_s : array_like (q,)
    ghi_clear : ndarray (p, q)
        Clear-sky GHI at the valid times [W m-2] (the weights are its square).
    """
    from skycast.forecast.folder import blend, blend_weights

    xi = np.asarray(kt_images, float)
    p, q, n_t = xi.shape
    kp = np.asarray(kt_persistence, float)
    km = np.asarray(kt_mean, float)
    if kp.shape != xi.shape or km.shape != xi.shape:
        raise BadInputError("forecast blend", f"components of shapes {xi.shape}, {kp.shape}, "
                            f"{km.shape}")
    obs, known = verified_outcomes(kt_at_issue, issue_ns, horizons_s, match_s=match_s)
    it = np.asarray(issue_ns, np.int64)
    measured = np.isfinite(np.asarray(kt_at_issue, float)).any(axis=0)
    cols = np.flatnonzero(measured)
    weights = np.zeros((p, q, 2))
    weights[..., 1] = 1.0
    if cols.size:
        # one row per (issue, measured target), in issue order; all rows of an issue share its
        # training set, so one row per issue gives the weights
        comps = np.stack([kp[:, :, cols], km[:, :, cols], xi[:, :, cols]], axis=-1)
        comps = comps.transpose(0, 2, 1, 3).reshape(p * cols.size, q, 3)
        o = obs[:, :, cols].transpose(0, 2, 1).reshape(p * cols.size, q)
        rows_it = np.repeat(it, cols.size)
        kn = np.repeat(known, cols.size, axis=0)
        wt = np.repeat(np.asarray(ghi_clear, float) ** 2, cols.size, axis=0)
        prior = np.zeros((p * cols.size, q, 2))
        prior[..., 1] = 1.0
        w = blend_weights(comps, o, rows_it, kn, wt, window_s=window_s, min_pairs=min_pairs,
                          prior=prior, rows=np.arange(p) * cols.size)
        weights = w.reshape(p, cols.size, q, 2)[:, 0]
    full = np.stack([kp, km, xi], axis=-1)
    out = blend(full, np.broadcast_to(weights[:, :, None, :], (p, q, n_t, 2)))
    out = np.where(np.isfinite(xi) | np.isfinite(kp), out, np.nan)
    return out, weights
