"""Which motion carries the shading clouds: the velocity the ray trace advects with.

A single camera's map is built at one height, the lowest cloud base (the ceilometer's), and
the motion stage reports the pooled motion of the whole map and, where the vectors fall into
two clusters, the apparent motion of each layer (:mod:`skycast.motion.layers`). Under thin
cirrus above cumulus the pooled motion is a mix of both: on the demo twin day (cumulus at
(6, 3) m s-1 at 1,400 m, cirrus at (14, 4) m s-1 at 7,000 m, which on the 1,400-m map moves at
(2.8, 0.8)) the filtered pooled motion was (4.2, 1.6) m s-1, a third too slow for the cumulus,
so after 10 minutes the traced cumulus shadows lay 1.3 km behind the real ones, beyond the size
of a cloud cell, and the forecast's correlation with the measured clear-sky index fell to
0.07 at 10 min and -0.05 at 15 min (docs/FORECAST.md).

:class:`VelocityChooser` picks, per issue, among the pooled motion and the layers' (ordered by
speed, :func:`ordered_candidates`) the one whose checks verified best on the issues before:
the class map of the image ``lag`` before the issue advected by each candidate to the issue
time, ray traced along the sun's line of sight of the measured point targets (eq. 6.2) and
compared with the clear-sky index measured at the issue. What shades a ground point is what
the rule scores, whatever the detector calls it: a first rule that scored the agreement of the
thick class between the advected earlier map and the issue's map chose the cirrus on the demo
day (its detector calls much of the thin cirrus thick) and was dropped.

References
----------
Urquhart, B. (2014), sections 4.3 and 6.2 (the cloud map, its motion and the shadows).
Peng, Z. et al. (2015). 3D cloud detection and tracking system for solar forecast using
multiple sky imagers. Solar Energy 118, 496-519. doi:10.1016/j.solener.2015.05.037
"""

from __future__ import annotations

import numpy as np

__all__ = ["ordered_candidates", "VelocityChooser"]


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
    """Which candidate velocity the forecast advects with, from how each verified (module
    docstring).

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
