"""The fill of unknown sky (skycast.forecast.fill) against a direct computation and an AR(1)
series whose autocorrelation is known analytically (r(h) = phi^(h / step))."""

import numpy as np
import pytest
from scipy.signal import lfilter

from skycast.errors import BadInputError
from skycast.forecast.fill import lag_autocorrelation, unknown_fill_kt

STEP_NS = 30 * 10**9


def _direct(x, hi, lag, window_bins):
    """The estimator of the module docstring, written out with a loop (independent code)."""
    w = x[hi - window_bins + 1: hi + 1]
    m = np.nanmean(w)
    cnt = np.isfinite(w).sum()
    var = np.nansum((w - m) ** 2) / cnt
    prs = [(w[j] - m) * (w[j + lag] - m) for j in range(w.size - lag)
           if np.isfinite(w[j]) and np.isfinite(w[j + lag])]
    return min(max(sum(prs) / len(prs) / var, 0.0), 1.0)


def test_matches_a_direct_computation_with_gaps():
    rng = np.random.default_rng(3)
    n = 600
    x = np.cumsum(rng.normal(0, 0.05, n)) % 1.0
    x[rng.random(n) < 0.1] = np.nan
    times = (np.arange(n, dtype=np.int64) + 1) * STEP_NS     # bin b ends at (b + 1) step
    issues = times[[300, 450, 599]]
    lags = np.array([30.0, 150.0, 600.0])
    r = lag_autocorrelation(times, x, issues, lags, window_s=240 * 30.0, min_pairs=5)
    for i, hi in enumerate([300, 450, 599]):
        for k, lag in enumerate([1, 5, 20]):
            assert r[i, k] == pytest.approx(_direct(x, hi, lag, 240), abs=1e-9)


def test_recovers_an_ar1_autocorrelation():
    rng = np.random.default_rng(0)
    phi, n = 0.9, 100_000
    x = lfilter([1.0], [1.0, -phi], rng.normal(0, 0.1, n))
    times = (np.arange(n, dtype=np.int64) + 1) * STEP_NS
    r = lag_autocorrelation(times, 0.6 + x, times[[-1]], [30.0, 300.0, 900.0],
                            window_s=n * 30.0)
    # Bartlett's sampling error of an AR(1) autocorrelation with 100,000 points: 0.01
    np.testing.assert_allclose(r[0], [phi, phi ** 10, phi ** 30], atol=0.03)


def test_uses_nothing_after_the_issue_and_falls_back_to_persistence():
    times = (np.arange(400, dtype=np.int64) + 1) * STEP_NS
    x = np.full(400, 0.8)                       # no variance: persistence
    r = lag_autocorrelation(times, x, times[[200]], [300.0])
    assert r[0, 0] == 1.0
    y = np.where(np.arange(400) < 201, 0.8, np.random.default_rng(1).random(400))
    assert lag_autocorrelation(times, y, times[[200]], [300.0])[0, 0] == 1.0
    few = lag_autocorrelation(times[:10], x[:10] + np.arange(10), times[[9]], [30.0])
    assert few[0, 0] == 1.0                     # fewer than 20 pairs


def test_fill_between_persistence_and_the_mean():
    pers, mean = np.array([[1.0, 0.2]]), np.array([[0.6, 0.6]])
    r = np.array([[1.0, 0.5, 0.0]])
    f = unknown_fill_kt("blend", pers, mean, r)
    np.testing.assert_allclose(f[0], [[1.0, 0.2], [0.8, 0.4], [0.6, 0.6]])
    np.testing.assert_allclose(unknown_fill_kt("persistence", pers, mean, r)[0],
                               [[1.0, 0.2]] * 3)
    np.testing.assert_allclose(unknown_fill_kt("blend", pers, np.full((1, 2), np.nan), r)[0],
                               [[1.0, 0.2]] * 3)
    with pytest.raises(BadInputError, match="persistence"):
        unknown_fill_kt("climatology", pers, mean, r)


def test_folder_blend_weights_start_at_the_prior_and_learn_the_images():
    """skycast.forecast.folder.blend_weights: before any verified forecast the weights are the
    prior (persistence relaxed toward the two-hour mean); once an image forecast that is right
    has been verified often enough its weight grows toward 1."""
    from skycast.forecast.folder import blend, blend_weights

    rng = np.random.default_rng(4)
    p, q = 120, 2
    issues = np.arange(p, dtype=np.int64) * 60 * 10**9
    valid = issues[:, None] + np.array([0, 300], np.int64)[None, :] * 10**9
    truth = rng.uniform(0.2, 1.0, (p, q))
    ksp = rng.uniform(0.2, 1.0, (p, 1)).repeat(q, 1)
    k2h = np.full((p, q), 0.6)
    comps = np.stack([ksp, k2h, truth + rng.normal(0, 0.01, (p, q))], axis=-1)
    prior = np.broadcast_to(np.array([0.4, 0.0]), (p, q, 2))
    w = blend_weights(comps, truth, issues, valid, np.ones((p, q)), prior=prior)
    np.testing.assert_allclose(w[0], [[0.4, 0.0]] * q)          # nothing verified yet
    assert w[-1, 1, 1] > 0.7 and w[-1, 1, 0] < 0.3               # the images verified
    k = blend(comps, w)
    late = slice(60, None)
    assert np.sqrt(np.mean((k[late] - truth[late]) ** 2)) < \
        0.5 * np.sqrt(np.mean((ksp[late] - truth[late]) ** 2))
    w0 = blend_weights(comps, truth, issues, valid, np.ones((p, q)))
    np.testing.assert_allclose(w0[0], 0.0)                       # no prior: smart persistence


def test_folder_blend_prior_is_the_images_and_bad_images_lose_their_weight():
    """skycast.forecast.folder.blend_prior: the image forecast alone (its unseen sky already
    carries the series' predictor); where the images verify badly and smart persistence is
    right, the fitted weight of the images falls from that prior toward 0."""
    from skycast.forecast.folder import blend, blend_prior, blend_weights

    rng = np.random.default_rng(5)
    p, q = 160, 2
    pri = blend_prior(np.full((p, q), 0.7))
    assert pri.shape == (p, q, 2)
    np.testing.assert_allclose(pri[..., 0], 0.0)
    np.testing.assert_allclose(pri[..., 1], 1.0)
    issues = np.arange(p, dtype=np.int64) * 60 * 10**9
    valid = issues[:, None] + np.array([0, 300], np.int64)[None, :] * 10**9
    truth = rng.uniform(0.2, 1.0, (p, q))
    ksp = truth + rng.normal(0, 0.01, (p, q))                   # the series is right
    comps = np.stack([ksp, np.full((p, q), 0.6), rng.uniform(0.2, 1.0, (p, q))], axis=-1)
    w = blend_weights(comps, truth, issues, valid, np.ones((p, q)), prior=pri)
    np.testing.assert_allclose(w[0], [[0.0, 1.0]] * q)          # nothing verified yet
    assert w[-1, 1, 1] < 0.3
    late = slice(80, None)
    k = blend(comps, w)
    assert np.sqrt(np.mean((k[late] - truth[late]) ** 2)) < \
        0.5 * np.sqrt(np.mean((comps[late, :, 2] - truth[late]) ** 2))
