"""The velocity the ray trace advects with (skycast.forecast.steering): the pooled motion or a
resolved layer's, whichever verified best on the issues before (seed sections 4.3 and 6.2)."""

from __future__ import annotations

import numpy as np

from skycast.motion.advect import advect_many


def _field(seed: int, n: int = 128) -> np.ndarray:
    """Thick cumulus cells (class 2) on clear sky, a ring of unknown sky at the edge."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    f = gaussian_filter(rng.normal(size=(n, n)), 4.0)
    m = np.where(f > np.quantile(f, 0.65), 2, 0).astype(np.uint8)
    m[:4] = 255
    return m


def test_the_chooser_takes_the_motion_whose_checks_verify():
    """Each issue: the image 180 s before, advected by each candidate, traced to six ground
    points and compared with their measured clear-sky index (thick cloud 0.45, clear 1.0 under
    the true motion). After enough issues the true (faster) layer wins; before, the pooled."""
    from skycast.forecast.shadow import shadow_classes
    from skycast.forecast.steering import VelocityChooser, ordered_candidates
    from skycast.motion.cloudmap import CloudMapGrid

    grid = CloudMapGrid.covering(1400.0, max_zenith_deg=70.0, n=128)
    true = np.array([6.0, 3.0])
    cands = ordered_candidates(np.array([4.2, 1.6]), [true, np.array([2.8, 0.8])])
    assert [tuple(c) for c in cands[1:]] == [(2.8, 0.8), (6.0, 3.0)]
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(-800, 800, (6, 2)), np.zeros(6)])
    ch = VelocityChooser()
    picks = []
    for k in range(12):
        early = _field(10 + k)
        now = advect_many(early, true, [180.0], spacing_m=grid.spacing_m)[0]
        cls = shadow_classes(now, grid, 1400.0, pts, 30.0, 120.0)
        kt = np.where(cls == 2, 0.45, np.where(cls == 0, 1.0, np.nan))
        ch.update(early, 180.0, cands, grid=grid, layer_height_m=1400.0, points_enu_m=pts,
                  sun_zenith_deg=30.0, sun_azimuth_deg=120.0, kt_measured=kt)
        picks.append(ch.choose())
    assert picks[:4] == [0, 0, 0, 0] and picks[-1] == 2
