"""Dark response (seed section 2.5.2) against a synthetic sensor with known truth."""

import numpy as np
import pytest

from skycast.characterise.dark import QUANTISATION_VAR, characterise_dark, dark_frames
from skycast.characterise.stack import Level, level_stats, levels_from_arrays, welford_update
from skycast.errors import BadInputError

SHAPE = (96, 128)
TIMES = np.geomspace(0.001, 2.0, 12)  # seed: 25 times from 1 ms to 2 s


def _sensor(seed=0):
    rng = np.random.default_rng(seed)
    bias = 40 + rng.normal(0, 1.5, (1, SHAPE[1])) + rng.normal(0, 0.5, SHAPE)
    rate = 4.0 * rng.lognormal(0, 0.3, SHAPE)  # counts per s
    hot = np.zeros(SHAPE, bool)
    hot.flat[rng.choice(hot.size, 40, replace=False)] = True
    rate[hot] = 150.0 * rng.lognormal(0, 0.5, hot.sum())
    expo = np.ones(SHAPE)
    nl = np.flatnonzero(hot)[:20]
    expo.flat[nl] = 1.8
    return bias, rate, hot, expo


def _levels(bias, rate, expo, *, reps=8, rn=3.6, seed=1):
    rng = np.random.default_rng(seed)
    stacks = []
    for t in TIMES:
        mean = bias + rate * t**expo
        st = mean[None] + rng.normal(0, rn, (reps, *SHAPE))
        stacks.append(np.clip(np.rint(st), 0, 4095).astype(np.uint16))
    return levels_from_arrays(TIMES, stacks)


def test_welford_numba_matches_numpy_and_two_pass():
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 4096, (7, 1100, 1000)).astype(np.uint16)  # large: numba path
    out = {}
    for meth in ("numba", "numpy"):
        mean = np.zeros(frames.shape[1:])
        m2 = np.zeros(frames.shape[1:])
        for i, f in enumerate(frames):
            welford_update(f, mean, m2, i + 1, 4095, method=meth)
        out[meth] = (mean, m2 / 6)
    np.testing.assert_allclose(out["numba"][0], frames.mean(0), rtol=1e-12)
    np.testing.assert_allclose(out["numba"][1], frames.var(0, ddof=1), rtol=1e-9)
    np.testing.assert_allclose(out["numpy"][1], out["numba"][1], rtol=1e-9)


def test_dark_recovers_bias_current_hot_pixels_and_read_noise():
    bias, rate, hot, expo = _sensor()
    res = characterise_dark(_levels(bias, rate, expo), full_scale=4095)
    s = res.summary()
    # read noise: 3.6 counts planted, the rounding's 1/12 count^2 removed (2 %)
    assert s["read_noise_counts"] == pytest.approx(3.6, rel=0.02)
    assert np.abs(res.bias - bias)[~hot].mean() < 0.6  # per pixel, 8 x 12 frames
    assert s["bias_counts"] == pytest.approx(bias[~hot].mean(), abs=0.05)
    assert s["dark_current_counts_per_s"] == pytest.approx(np.median(rate[~hot]), rel=0.03)
    found = res.hot & hot
    assert found.sum() >= 0.95 * hot.sum()
    assert (res.hot & ~hot).sum() <= 0.01 * res.hot.sum()
    # the dark reference a_ij(t) at a bracket's times (t, 4t, 16t = 3, 12, 48 ms)
    t = np.array([0.003, 0.012, 0.048])
    ref = res.reference(t)
    true = bias[None] + rate[None] * t[:, None, None] ** expo[None]
    assert ref.shape == (3, *SHAPE)
    assert np.median(np.abs(ref - true)[:, ~hot]) < 0.5  # counts
    assert np.median(np.abs(ref - true)[:, hot]) < 2.0
    np.testing.assert_allclose(dark_frames(res.coef, t), ref)


def test_dark_quantisation_constant():
    assert QUANTISATION_VAR == pytest.approx(1 / 12)


def test_saturated_or_lit_dark_frame_is_named():
    bias, rate, hot, expo = _sensor()
    stacks = [np.full((3, *SHAPE), 40, np.uint16) for _ in TIMES[:3]]
    stacks[1][2] = 4095  # a saturated frame
    with pytest.raises(BadInputError, match=r"frame 1\.\d+ms_02.*full scale 4095"):
        characterise_dark(levels_from_arrays(TIMES[:3], stacks), full_scale=4095)
    stacks[1][2] = 2500  # lit, not saturated
    with pytest.raises(BadInputError, match=r"ms_02: .*not dark"):
        characterise_dark(levels_from_arrays(TIMES[:3], stacks), full_scale=4095)


def test_dark_needs_two_times_and_repeats():
    one = [np.full((3, *SHAPE), 40, np.uint16)]
    with pytest.raises(BadInputError, match="two or more integration times"):
        characterise_dark(levels_from_arrays(TIMES[:1], one), full_scale=4095)
    single = [np.full((1, *SHAPE), 40, np.uint16), np.full((1, *SHAPE), 40, np.uint16)]
    with pytest.raises(BadInputError, match="at least two frames"):
        characterise_dark(levels_from_arrays(TIMES[:2], single), full_scale=4095)


def test_level_stats_rejects_mixed_sizes_and_overflow():
    lv = Level(0.01, iter([("a.png", np.zeros((4, 5), np.uint16)),
                           ("b.png", np.zeros((5, 4), np.uint16))]))
    with pytest.raises(BadInputError, match="b.png: frame is 4x5 px but the series is 5x4"):
        level_stats(lv, shape=None, full_scale=4095)
    lv = Level(0.01, iter([("c.png", np.full((4, 5), 65520, np.uint16))]))
    with pytest.raises(BadInputError, match="c.png: count 65520 exceeds the full scale 4095"):
        level_stats(lv, shape=None, full_scale=4095)
