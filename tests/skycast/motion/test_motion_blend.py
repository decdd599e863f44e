"""Motion that does not hurt: regional vectors, the advection/persistence blend, its causal
weights, and folder-mode scoring on evolving synthetic skies with known truth
(:mod:`skycast.motion.synthetic`)."""

import numpy as np
import pytest
from motion_synth import shifted_pair

from skycast.motion.blend import N_CANDIDATES, WEIGHTS, agreement_curve, blend, causal_weights
from skycast.motion.regional import regional_motion
from skycast.twin.clouds import synthesize_field


def test_blend_keeps_persistence_where_unsure_or_unseen():
    per = np.array([1, 1, 0, 0, 1], np.float32)
    adv = np.array([0.0, 0.0, 1.0, np.nan, 0.0], np.float32)
    conf = np.array([1.0, 0.4, 1.0, 1.0, 1.0], np.float32)
    obs = np.array([0, 1, 1, 1, 0])
    p = blend(per, adv, conf, 1.0)
    assert p.tolist() == pytest.approx([0.0, 1.0 - 0.4, 1.0, 0.0, 0.0])
    assert np.array_equal(blend(per, adv, conf, 0.0), per)  # weight 0: persistence
    # the unseen source (NaN) keeps persistence whatever the weight
    assert blend(per, adv, conf, 1.0)[3] == 0.0
    curve = agreement_curve(per, adv, conf, obs)
    assert curve[0] == pytest.approx(np.mean(per == obs))
    assert curve[len(WEIGHTS) - 1] == pytest.approx(np.mean((p > 0.5) == obs))
    # the last candidate ignores the confidence (full advection), unseen sources still persist
    full = blend(per, adv, np.ones(5, np.float32), 1.0)
    assert full[1] == 0.0 and full[3] == 0.0
    assert curve[-1] == pytest.approx(np.mean((full > 0.5) == obs))


def test_causal_weights_use_only_verified_issues():
    t = np.arange(40) * 60.0
    target = t + 300.0
    curves = np.zeros((40, N_CANDIDATES))
    curves[:, 0] = 0.80
    curves[:, -1] = np.where(t < 1200, 0.85, 0.70)  # advection good first, then bad
    pick = causal_weights(t, target, curves, min_history=3, window_s=600)
    # three issues (0, 60, 120 s) verify by 420 s: persistence before, advection from then on
    assert np.all(pick[t < 420] == 0)
    assert np.all(pick[(t >= 420) & (t < 1200)] == N_CANDIDATES - 1)
    # after the change, the window (600 s of verified issues) turns back to persistence
    assert np.all(pick[t >= 1200 + 300 + 600] == 0)
    # the future cannot leak: changing an issue's own and later curves leaves its pick alone
    alt = curves.copy()
    alt[20:, -1] = 1.0
    assert causal_weights(t, target, alt, min_history=3, window_s=600)[20] == pick[20]


def test_regional_motion_of_a_rigid_shift_is_confident_and_right():
    a, b = shifted_pair(160, 2.6, 1.7, outer_scale_m=800.0)
    rm = regional_motion(a, b, 30.0, spacing_m=40.0)
    assert len(rm.layers) == 1
    assert (rm.u_ms, rm.v_ms) == pytest.approx((2.6 * 40 / 30, 1.7 * 40 / 30), abs=0.1)
    inner = np.zeros(a.shape, bool)
    inner[40:-40, 40:-40] = True
    assert np.median(rm.confidence[inner]) > 0.7
    # an unrelated second image (clouds re-formed, nothing moved consistently): low confidence
    c = synthesize_field(160, 25.0, 800.0, seed=99).astype(np.float32)
    rn = regional_motion(a, c, 30.0, spacing_m=40.0)
    assert np.median(rn.confidence[inner]) < 0.5 * np.median(rm.confidence[inner])


def test_regional_motion_gives_each_layer_its_own_vector():
    """Two regions moving differently (east half (3, 0) cells, west half (0, -3) cells per
    pair): two layers, and the field in each half follows its own layer."""
    a1, b1 = shifted_pair(160, 3.0, 0.0, seed=4, outer_scale_m=800.0)
    a2, b2 = shifted_pair(160, 0.0, -3.0, seed=5, outer_scale_m=800.0)
    a, b = a2.copy(), b2.copy()
    a[:, 80:], b[:, 80:] = a1[:, 80:], b1[:, 80:]
    rm = regional_motion(a, b, 30.0, spacing_m=30.0)
    assert len(rm.layers) == 2
    cells = rm.velocity_ms * 30.0 / 30.0  # m/s -> cells per pair (dt 30 s, 30 m cells)
    assert np.median(cells[0][40:120, 100:140]) == pytest.approx(3.0, abs=0.3)
    assert np.median(cells[1][40:120, 20:60]) == pytest.approx(-3.0, abs=0.3)
    assert abs(np.median(cells[1][40:120, 100:140])) < 0.3


def _folder_curves(seq, horizons_min, method="dis"):
    """Folder mode in-process (as skycast.tasks.motion_folder, without the worker pool)."""
    from skycast.motion.folder import (
        estimate_geometry,
        evaluate_pair,
        prepare_frame,
        score_sequence,
    )

    geom = estimate_geometry(seq.images[:: max(1, len(seq.images) // 8)], map_px=192)
    frames = [prepare_frame(im, geom) for im in seq.images]
    t = seq.times_s
    hs = [60.0 * h for h in horizons_min]
    res, issue, target = [], [], []
    for i in range(1, len(frames)):
        tg, tt = [], []
        for h in hs:
            j = int(np.argmin(np.abs(t - (t[i] + h))))
            hit = abs(t[j] - t[i] - h) < 1.0
            tg.append(frames[j] if hit else None)
            tt.append(t[j] if hit else np.nan)
        res.append(evaluate_pair(frames[i - 1], frames[i], tg, t[i] - t[i - 1], hs, geom,
                                 method=method))
        issue.append(t[i])
        target.append(tt)
    return score_sequence(res, np.array(issue), np.array(target),
                          [f.cloud_fraction for f in frames[1:]])


def test_rigid_motion_gains_clearly():
    from skycast.motion.synthetic import evolving_sequence

    seq = evolving_sequence(20, 30.0, image_px=160, velocity_ms=(12.0, 5.0), evolution_s=36000,
                            outer_scale_m=3000.0, field_px=512, spacing_m=40.0, seed=2)
    sc = _folder_curves(seq, [1, 2])
    for a, p in zip(sc["advected"], sc["persistence"], strict=True):
        assert a > p + 0.03, sc


@pytest.mark.slow
@pytest.mark.parametrize("case", ["evolving", "shear", "boiling", "calibrated"])
def test_evolving_skies_advected_never_below_persistence(case):
    """Truth: clouds that grow and decay (a quarter of the variance in fragments living two
    minutes), sheared motion, or barely drifting boiling clouds seen through another lens than
    the assumed one with a fixed haze band the detector calls cloud (where the former
    unblended advection lost at every horizon, docs/MOTION.md), or the two-layer sky calibrated
    on the real day's persistence curve (a nearly still deck over short-lived cumulus, where
    the unblended advection also lost at every horizon); the blend must not lose to
    persistence at any horizon (tolerance 0.002, the issue's tie)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
    from motion_curves import CASES

    from skycast.motion.synthetic import evolving_sequence

    seq = evolving_sequence(36, 60.0, image_px=160, field_px=512, spacing_m=40.0, seed=5,
                            **CASES[case])
    sc = _folder_curves(seq, [1, 2, 5, 10])
    for a, p in zip(sc["advected"], sc["persistence"], strict=True):
        assert a >= p - 0.002, sc
