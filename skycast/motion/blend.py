"""Confidence-weighted blend of advection and persistence, and its causal weight per horizon.

Advection is only as good as the vectors and only as long as the clouds keep their shape. The
forecast at lead ``h`` is a cloud probability per cell

    p_h(x) = w_h c_h(x) a_h(x) + (1 - w_h c_h(x)) P(x),         clouds where p_h(x) > 0.5

- ``P``: persistence, the current binary mask;
- ``a_h``: the advected cloud probability: the current mask (1 cloud, 0 clear) carried along
  the regional field (:mod:`skycast.motion.regional`, semi-Lagrangian,
  :func:`skycast.motion.advect.advect_many`) and smoothed by the position uncertainty
  ``sigma_h = clip(s h, sigma_floor, sigma_max)`` [cells] (``s`` the supporting vectors' spread):
  small features whose position is uncertain at that lead are filtered out, the scale
  dependence of predictability of Germann and Zawadzki (2002). Where the trajectory starts
  outside the view or on an unseen cell (sun, obstruction, beyond the map) ``a_h`` is unknown
  and the cell keeps persistence: no unseen sky is advected into the view;
- ``c_h``: the confidence of the vectors (:func:`skycast.motion.regional.regional_motion`) at
  the trajectory's start;
- ``w_h``: the horizon's weight, one of :data:`WEIGHTS` (or full advection, ``w c = 1``). With binary ``P`` the blend overturns
  persistence only where ``w c a > 0.5`` (clouds arriving) or ``w c (1 - a) > 0.5`` (clouds
  leaving), so ``w_h`` sets how sure the advection must be to win; ``w_h = 0`` is persistence.

**Causal weight** (:func:`causal_weights`): the best weight at each horizon is what has verified
best in the recent past of the same sequence. For an issue at time ``t`` the candidates' mean
agreement is taken over the earlier issues whose target time is at or before ``t`` (their
verifying image has been seen) within ``window_s``; the best candidate is used when it beat
persistence there by more than ``margin``, else persistence. This is the skill-based blending
of STEPS (Bowler et al. 2006), where each component's weight follows its measured skill at
each lead time, with the lead-time decay measured on the sequence itself instead of assumed:
where the clouds decorrelate faster than the vectors can follow, the weight falls to
persistence. Until ``min_history`` issues have verified at a horizon, it takes the pick of the
next shorter horizon at the same issue (skill at a longer lead is taken to be no better than at
a shorter one: where even the shorter lead chose persistence, so does the longer); the shortest
horizon starts with persistence.

References
----------
Urquhart, B. (2014), section 6.2 (advection of the cloud map).
Germann, U., Zawadzki, I. (2002). Scale-dependence of the predictability of precipitation from
continental radar images. Part I. Mon. Wea. Rev. 130, 2859-2873.
doi:10.1175/1520-0493(2002)130<2859:SDOTPO>2.0.CO;2
Bowler, N. E., Pierce, C. E., Seed, A. W. (2006). STEPS: a probabilistic precipitation
forecasting scheme which merges an extrapolation nowcast with downscaled NWP. Q. J. R.
Meteorol. Soc. 132, 2127-2155. doi:10.1256/qj.04.100
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.motion.advect import departure_points, sample_map
from skycast.motion.cloudmap import smooth_map

__all__ = ["WEIGHTS", "N_CANDIDATES", "candidate_weights", "advected_probability", "blend", "agreement_curve", "causal_weights"]

WEIGHTS = (0.0, 0.6, 0.7, 0.8, 0.9, 1.0)
"""Candidate horizon weights ``w_h``; index 0 is persistence (``w <= 0.5`` never overturns it).
:func:`agreement_curve` adds one last candidate, full advection (``w = 1`` with ``c = 1``)."""
N_CANDIDATES = len(WEIGHTS) + 1


def advected_probability(cloud_map: np.ndarray, velocity_ms: np.ndarray,
                         confidence: np.ndarray, horizons_s: Sequence[float], *,
                         spacing_m: float, spread_ms: float = 0.0,
                         sigma_floor_cells: float = 0.5, sigma_max_cells: float = 6.0
                         ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Advected cloud probability ``a_h`` and confidence ``c_h`` maps for each horizon.

    Parameters
    ----------
    cloud_map : ndarray (rows, cols) uint8
        Current mask on the map: 0 clear, 1 cloud, 255 unseen.
    velocity_ms : ndarray (2, rows, cols) or (2,)
        Regional (u east, v north) [m s-1].
    confidence : ndarray (rows, cols)
        Vector confidence in [0, 1].
    horizons_s : sequence of float
        Increasing lead times [s].
    spacing_m : float
        Grid spacing [m].
    spread_ms : float
        Spread of the vectors [m s-1]: position uncertainty ``spread * h`` [m].
    sigma_floor_cells, sigma_max_cells : float
        Bounds of the smoothing scale [cells].

    Returns
    -------
    list of (a_h, c_h), float32 (rows, cols); ``a_h`` NaN where unknown
    """
    m = np.asarray(cloud_map)
    f = np.where(m == 255, np.nan, (m == 1).astype(np.float32)).astype(np.float32)
    pts = departure_points(velocity_ms, list(horizons_s), m.shape, spacing_m=spacing_m)
    c0 = np.asarray(confidence, np.float32)
    both = [sample_map(f, px, py) for px, py in pts]
    conf = [sample_map(c0, px, py) for px, py in pts]
    out = []
    for h, a, c in zip(horizons_s, both, conf, strict=True):
        sig = float(np.clip(abs(spread_ms) * h / spacing_m, sigma_floor_cells, sigma_max_cells))
        out.append((smooth_map(a, sig), np.nan_to_num(c)))
    return out


def blend(persistence: np.ndarray, advected: np.ndarray, confidence: np.ndarray,
          weight: float) -> np.ndarray:
    """Cloud probability ``w c a + (1 - w c) P`` (``P`` where ``a`` is unknown)."""
    p = np.asarray(persistence, np.float32)
    a = np.asarray(advected, np.float32)
    wc = np.float32(weight) * np.clip(np.asarray(confidence, np.float32), 0, 1)
    known = np.isfinite(a)
    return np.where(known, wc * np.where(known, a, 0) + (1 - wc) * p, p)


def candidate_weights() -> np.ndarray:
    """``w`` of every candidate of :func:`agreement_curve` (the last one ignores ``c``)."""
    return np.asarray((*WEIGHTS, 1.0), float)


def agreement_curve(persistence: np.ndarray, advected: np.ndarray, confidence: np.ndarray,
                    observed: np.ndarray) -> np.ndarray:
    """Agreement of the thresholded blend with the observed mask for each candidate.

    All arrays hold the scored pixels only (1-D, same length); ``persistence`` and
    ``observed`` are 0/1. Returns float (:data:`N_CANDIDATES`,): one entry per weight of
    :data:`WEIGHTS` (entry 0 persistence), then full advection (confidence taken as 1; unseen
    sources still keep persistence).
    """
    obs = np.asarray(observed) == 1
    full = np.ones_like(np.asarray(confidence, np.float32))
    out = [float(np.mean((blend(persistence, advected, confidence, w) > 0.5) == obs))
           for w in WEIGHTS]
    out.append(float(np.mean((blend(persistence, advected, full, 1.0) > 0.5) == obs)))
    return np.array(out)


def causal_weights(issue_s: np.ndarray, target_s: np.ndarray, curves: np.ndarray, *,
                   window_s: float = 1800.0, min_history: int = 5, margin: float = 0.0,
                   fallback: np.ndarray | None = None) -> np.ndarray:
    """Index of the weight used at each issue, from the issues verified before it.

    Parameters
    ----------
    issue_s, target_s : ndarray (n,)
        Issue and target (verification) times of one horizon's forecasts [s].
    curves : ndarray (n, k)
        Agreement of each candidate weight per issue (:func:`agreement_curve`); column 0 is
        persistence. NaN rows (no target) are ignored.
    window_s : float
        Only issues within this time before the current one count [s].
    min_history : int
        Verified issues needed before anything but persistence is used.
    margin : float
        The best candidate must beat persistence's mean agreement by more than this.
    fallback : ndarray (n,) of int, optional
        The pick where fewer than ``min_history`` issues have verified (default persistence,
        0); :func:`skycast.motion.folder.score_sequence` passes the next shorter horizon's.

    Returns
    -------
    ndarray (n,) int: the chosen column per issue (0 = persistence)
    """
    t0 = np.asarray(issue_s, float)
    t1 = np.asarray(target_s, float)
    c = np.asarray(curves, float)
    ok = np.all(np.isfinite(c), axis=1)
    out = np.zeros(t0.size, dtype=int)
    for i in range(t0.size):
        hist = ok & (t1 <= t0[i]) & (t0 >= t0[i] - window_s)
        if hist.sum() < min_history:
            out[i] = 0 if fallback is None else int(fallback[i])
            continue
        mean = c[hist].mean(axis=0)
        k = int(np.argmax(mean))
        if mean[k] - mean[0] > margin:
            out[i] = k
    return out
