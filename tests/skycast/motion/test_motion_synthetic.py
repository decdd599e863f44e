"""Evolving synthetic skies (:mod:`skycast.motion.synthetic`): the perfect-vector advection of
the truth (the ceiling reported by bench/motion_curves.py beside persistence) and a second
layer with its own wind and lifetime."""

import numpy as np

from skycast.motion.synthetic import evolving_sequence

SMALL = dict(image_px=96, field_px=256, spacing_m=60.0, outer_scale_m=3000.0,
             inner_scale_m=300.0)


def _agree(a, b):
    s = (a != 255) & (b != 255)
    return float(np.mean(a[s] == b[s]))


def test_truth_advection_of_a_frozen_rigid_sky_is_the_future_truth():
    """Evolution off (one field for the whole run): carrying the truth along the true motion
    reproduces the truth at ``t + h`` exactly, while persistence does not."""
    seq = evolving_sequence(4, 60.0, velocity_ms=(8.0, -3.0), evolution_s=1e9, seed=1,
                            truth_advection_s=(60.0, 120.0), **SMALL)
    assert set(seq.truth_advected) == {60.0, 120.0}
    for h, k in ((60.0, 1), (120.0, 2)):
        adv = seq.truth_advected[h]
        assert len(adv) == 4
        assert _agree(adv[0], seq.truth[k]) == 1.0
        assert _agree(seq.truth[0], seq.truth[k]) < 0.99


def test_truth_advection_loses_only_what_evolves():
    """Clouds that live minutes: the advected truth decorrelates (below 1), but stays above
    persistence of a moving sky; without motion the two coincide."""
    kw = dict(evolution_s=600.0, fast_share=0.3, fast_evolution_s=120.0, seed=2,
              truth_advection_s=(300.0,), **SMALL)
    seq = evolving_sequence(6, 60.0, velocity_ms=(8.0, 3.0), **kw)
    adv = _agree(seq.truth_advected[300.0][0], seq.truth[5])
    per = _agree(seq.truth[0], seq.truth[5])
    assert per < adv < 0.99
    still = evolving_sequence(6, 60.0, velocity_ms=(0.0, 0.0), **kw)
    assert np.array_equal(still.truth_advected[300.0][0], still.truth[0])


def test_a_slow_long_lived_deck_keeps_its_shape():
    """The second layer's own lifetime (``second_evolution_s``): a still deck that lives hours
    under short-lived cumulus keeps more of the mask than the same deck living minutes."""
    kw = dict(velocity_ms=(0.0, 0.0), cover=0.01, evolution_s=300.0, second_height_m=4000.0,
              second_velocity_ms=(0.0, 0.0), second_cover=0.5, seed=3, **SMALL)
    slow = evolving_sequence(6, 60.0, second_evolution_s=36000.0, **kw)
    fast = evolving_sequence(6, 60.0, **kw)
    assert _agree(slow.truth[0], slow.truth[5]) > 0.97
    assert _agree(fast.truth[0], fast.truth[5]) < _agree(slow.truth[0], slow.truth[5]) - 0.05


def test_calibrated_case_decays_like_the_real_day():
    """bench/motion_curves.py's ``calibrated`` sky: its truth loses mask agreement under
    persistence like the held-out real day (0.864 / 0.822 / 0.769 / 0.739 at 1 / 2 / 5 /
    10 min, docs/MOTION.md), within 0.03 at each lag on a shorter, coarser run."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
    from motion_curves import CASES, _truth_persistence

    seq = evolving_sequence(32, 60.0, image_px=120, seed=11, **CASES["calibrated"])
    for got, real in zip(_truth_persistence(seq), (0.864, 0.822, 0.769, 0.739), strict=True):
        assert abs(got - real) < 0.03, (got, real)
