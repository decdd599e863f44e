"""Which motion carries the shading clouds: the velocity the ray trace advects with.

A single camera's map is built at one height, the lowest cloud base (the ceilometer's), and
the motion stage reports the pooled motion of the whole map and, where the vectors fall into
two clusters, the apparent motion of each layer (:mod:`skycast.motion.layers`). Under thin
cirrus above cumulus the pooled motion is a mix of both: on the demo twin day (cumulus at
(6, 3) m s-1 at 1,400 m, cirrus at (14, 4) m s-1 at 7,000 m, which on the 1,400-m map moves at
(2.8, 0.8)) the filtered pooled motion was (4.2, 1.6) m s-1, a third too slow for the cumulus,
so after 10 minutes the traced cumulus shadows lay 1.3 km behind the real ones, beyond the size
of a cloud cell, and the forecast's correlation with the measured clear-sky index fell to
-0.05..0.07 at 10-15 min (docs/FORECAST.md).

What shades a ground point is thick cloud (seed section 6.2). :func:`choose_velocity` therefore
picks, among the candidate velocities (the pooled motion and each layer's), the one that best
carries the thick cloud of an earlier image onto the thick cloud of the issue's image: the
earlier map is advected by each candidate over the images' time difference
(:func:`skycast.motion.advect.advect_many`) and scored by the Jaccard index of thick cloud over
the cells known in both maps. Only images at or before the issue are used. With no candidate
scoring (no earlier image, no thick cloud) the pooled motion is kept.

References
----------
Urquhart, B. (2014), sections 4.3 and 6.2 (the cloud map, its motion and the shadows).
Peng, Z. et al. (2015). 3D cloud detection and tracking system for solar forecast using
multiple sky imagers. Solar Energy 118, 496-519. doi:10.1016/j.solener.2015.05.037
"""

from __future__ import annotations

import numpy as np

__all__ = ["choose_velocity", "thick_jaccard", "ordered_candidates", "VelocityChooser"]

THICK = 2


def thick_jaccard(a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """Jaccard index of thick cloud (class 2) of two class maps over the cells known in both
    (neither 255), and the number of cells thick in either (0: NaN)."""
    a = np.asarray(a)
    b = np.asarray(b)
    known = (a != 255) & (b != 255)
    ta = (a == THICK) & known
    tb = (b == THICK) & known
    union = int((ta | tb).sum())
    if union == 0:
        return float("nan"), 0
    return float((ta & tb).sum()) / union, union


def choose_velocity(earlier_map: np.ndarray | None, issue_map: np.ndarray, dt_s: float,
                    candidates, *, spacing_m: float, min_union_cells: int = 50
                    ) -> tuple[int, list[float]]:
    """Index of the candidate velocity that best carries ``earlier_map`` onto ``issue_map``
    (module docstring), and every candidate's score (NaN: not scored).

    Parameters
    ----------
    earlier_map, issue_map : ndarray (rows, cols) uint8
        Class maps (0 clear, 1 thin, 2 thick, 255 unknown) of an earlier image and of the
        issue's image on the same grid.
    dt_s : float
        Time from the earlier image to the issue's image [s] (> 0).
    candidates : sequence of (u, v)
        Candidate velocities [m s-1]; the first is the default (the pooled motion). NaN
        candidates are not scored.
    spacing_m : float
        Map grid spacing [m].
    min_union_cells : int
        Fewer cells thick in either map: not scored.
    """
    from skycast.motion.advect import advect_many

    cands = [np.asarray(c, float) for c in candidates]
    scores = [float("nan")] * len(cands)
    if earlier_map is None or not dt_s > 0:
        return 0, scores
    for k, c in enumerate(cands):
        if c.shape != (2,) or not np.isfinite(c).all():
            continue
        adv = advect_many(earlier_map, c, [float(dt_s)], spacing_m=spacing_m)[0]
        s, n = thick_jaccard(adv, issue_map)
        if n >= min_union_cells:
            scores[k] = s
    fin = [(s, -k) for k, s in enumerate(scores) if np.isfinite(s)]
    if not fin:
        return 0, scores
    best = max(fin)
    # the pooled motion unless another candidate carries the thick cloud better
    if np.isfinite(scores[0]) and best[0] <= scores[0]:
        return 0, scores
    return -best[1], scores


def ordered_candidates(pooled, layers) -> list[np.ndarray]:
    """``[pooled, slower layer, faster layer]`` (NaN where a layer was not resolved): the
    layers of the motion stage come in no fixed order, so they are told apart by speed."""
    nan = np.full(2, np.nan)
    lay = sorted((np.asarray(x, float) for x in layers if np.isfinite(x).all()),
                 key=lambda x: float(np.hypot(*x)))
    if len(lay) == 1:
        lay = [lay[0], nan]
    return [np.asarray(pooled, float)] + (lay[:2] if len(lay) >= 2 else [nan, nan])


class VelocityChooser:
    """Which candidate velocity the forecast advects with, from how each verified
    (:func:`verified_velocity` of the module docstring, second rule).

    At every issue, the class map of an earlier image (``lag`` before) is advected by each
    candidate to the issue time and ray traced along the sun's line of sight of the measured
    point targets (eq. 6.2); the classes become a clear-sky index with the seed's a-priori
    indices (clear 1.0, thin 0.725, thick 0.45, figure 6.9) and are compared with the clear-sky
    index measured at the issue (the last 60 s, known at the issue). The squared errors of the
    last ``memory`` issues are kept per candidate (in the order of
    :func:`ordered_candidates`); :meth:`choose` returns the candidate with the smallest mean
    error once ``min_issues`` have been scored, else the pooled motion (0). Everything used was
    measured or imaged at or before the issue.
    """

    KT = (1.0, 0.725, 0.45)

    def __init__(self, n_candidates: int = 3, *, memory: int = 20, min_issues: int = 5):
        self.err: list[list[float]] = [[] for _ in range(n_candidates)]
        self.memory = int(memory)
        self.min_issues = int(min_issues)

    def update(self, earlier_map: np.ndarray, dt_s: float, candidates, *, grid,
               layer_height_m: float, points_enu_m: np.ndarray, sun_zenith_deg: float,
               sun_azimuth_deg: float, kt_measured: np.ndarray) -> list[float]:
        """Score each candidate at one issue; returns the mean squared errors (NaN: none)."""
        from skycast.forecast.shadow import shadow_classes
        from skycast.motion.advect import advect_many

        k_obs = np.asarray(kt_measured, float)
        lut = np.full(256, np.nan)
        lut[0], lut[1], lut[2] = self.KT
        out = []
        for k, c in enumerate(candidates):
            c = np.asarray(c, float)
            e = float("nan")
            if c.shape == (2,) and np.isfinite(c).all() and dt_s > 0:
                adv = advect_many(earlier_map, c, [float(dt_s)], spacing_m=grid.spacing_m)[0]
                cls = shadow_classes(adv, grid, layer_height_m, points_enu_m, sun_zenith_deg,
                                     sun_azimuth_deg)
                pred = lut[cls]
                ok = np.isfinite(pred) & np.isfinite(k_obs)
                if ok.any():
                    e = float(np.mean((pred[ok] - k_obs[ok]) ** 2))
            if np.isfinite(e):
                self.err[k] = (self.err[k] + [e])[-self.memory:]
            out.append(e)
        return out

    def choose(self) -> int:
        """Index of the candidate whose recent checks verified best (0 until enough)."""
        scored = [(float(np.mean(e)), k) for k, e in enumerate(self.err)
                  if len(e) >= self.min_issues]
        if not scored or len(self.err[0]) < self.min_issues:
            return 0
        return min(scored)[1]
