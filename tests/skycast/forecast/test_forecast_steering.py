"""The velocity the ray trace advects with (skycast.forecast.steering): the pooled motion or a
resolved layer's, whichever carries the thick cloud of an earlier image onto the issue's image
(seed sections 4.3 and 6.2)."""

from __future__ import annotations

import numpy as np

from skycast.forecast.steering import choose_velocity, thick_jaccard
from skycast.motion.advect import advect_many


def _field(seed: int, n: int = 128) -> np.ndarray:
    """Thick cumulus cells (class 2) on clear sky, a ring of unknown sky at the edge."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    f = gaussian_filter(rng.normal(size=(n, n)), 4.0)
    m = np.where(f > np.quantile(f, 0.65), 2, 0).astype(np.uint8)
    m[:4] = 255
    return m


def test_the_layer_that_carries_the_thick_cloud_is_chosen():
    """Cumulus moving at (6, 3) m s-1 on a 40-m grid: an earlier image advected by the true
    motion matches the issue's image; a pooled motion a third too slow (a mix with a slower
    cirrus layer, as on the demo day) does not, and is replaced."""
    early = _field(1)
    true = np.array([6.0, 3.0])
    now = advect_many(early, true, [180.0], spacing_m=40.0)[0]
    k, scores = choose_velocity(early, now, 180.0, [np.array([4.2, 1.6]), np.array([2.8, 0.8]),
                                                    true], spacing_m=40.0)
    assert k == 2 and scores[2] > 0.95 and scores[0] < 0.8
    # the pooled motion is kept when it is the right one, or when nothing can be scored
    k, _ = choose_velocity(early, now, 180.0, [true, np.array([2.8, 0.8])], spacing_m=40.0)
    assert k == 0
    assert choose_velocity(None, now, 180.0, [true, true], spacing_m=40.0)[0] == 0
    clear = np.zeros_like(now)
    k, scores = choose_velocity(clear, clear, 180.0, [true, np.array([1.0, 0.0])],
                                spacing_m=40.0)
    assert k == 0 and all(np.isnan(scores))


def test_thick_jaccard_counts_only_cells_known_in_both():
    a = np.array([[2, 2, 0, 255]], np.uint8)
    b = np.array([[2, 0, 0, 2]], np.uint8)
    assert thick_jaccard(a, b) == (0.5, 2)
    assert np.isnan(thick_jaccard(np.zeros((2, 2), np.uint8), np.zeros((2, 2), np.uint8))[0])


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
