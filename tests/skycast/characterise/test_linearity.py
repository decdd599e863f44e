"""Exposure-pair response fit and linear window (seed section 2.5.4, fig. 2.8)."""

import numpy as np
import pytest

from skycast.characterise.linearity import (
    contiguous_run,
    exposure_pairs,
    fit_response,
    ratio_curve,
)
from skycast.errors import BadInputError

A_LO, S_LO, A_HI, KNEE, W_HI = 0.10, 120.0, 0.02, 4055.0, 800.0
FULL_WELL = 23600 * 0.174


def _d(s):
    return -A_LO * np.exp(-s / S_LO) - A_HI * np.exp((s - KNEE) / W_HI)


def _true_window(tol=0.01, gauge=(0.25 * 4095, 0.6 * 4095)):
    s = np.geomspace(1, FULL_WELL, 400_000)
    d = _d(s)
    m = s * (1 + d)
    g = (m >= gauge[0]) & (m <= gauge[1])
    rel = np.abs(np.expm1(np.log1p(d) - np.mean(np.log1p(d[g]))))
    ok = rel <= tol
    mid = np.argmin(np.abs(m - 1700))
    lo = mid
    while ok[lo - 1]:
        lo -= 1
    hi = mid
    while hi < len(s) - 1 and ok[hi + 1]:
        hi += 1
    return m[lo], m[hi]


def _series(noise: bool, seed=0, n=30_000):
    rng = np.random.default_rng(seed)
    rate = np.exp(rng.uniform(0, np.log(1.8), n)) * 7e4  # counts per s
    times = 0.1e-3 * 2 ** (np.arange(22) / 2)  # sqrt(2) steps
    s = np.minimum(rate[None] * times[:, None], FULL_WELL)
    x = s * (1 + _d(s))
    var = 0.174 * x + 13.0
    if noise:
        x = x + rng.normal(0, np.sqrt(var / 5))
    return times, x, var


def test_exposure_pairs():
    assert exposure_pairs([1, 2, 4, 8], max_ratio=4) == [(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)]


@pytest.mark.parametrize("noise", [False, True])
def test_fit_recovers_planted_window(noise):
    times, x, var = _series(noise)
    fit = fit_response(times, x, variances=var if noise else None, n_repeats=np.full(22, 5),
                       ceiling_counts=0.97 * FULL_WELL,
                       gauge_counts=(0.25 * 4095, 0.6 * 4095))
    lo, hi = _true_window()
    # within 5 % of the planted window at each end (the acceptance), 2 % without noise
    tol = 0.05 if noise else 0.02
    assert fit.window_counts[0] == pytest.approx(lo, rel=tol)
    assert fit.window_counts[1] == pytest.approx(hi, rel=tol)
    # the deviation itself (gain deficit of 10 % at zero signal, seed fig. 2.8's shape)
    assert fit.deviation(30.0) == pytest.approx(_d(30 / (1 + _d(30))) , abs=0.01)
    if noise:
        assert 0.8 < fit.rms_residual < 1.3  # residuals match the noise model


def test_linear_sensor_has_the_full_range_and_ratio_one():
    rng = np.random.default_rng(1)
    times = 0.1e-3 * 2 ** (np.arange(20) / 2)
    rate = np.exp(rng.uniform(0, np.log(1.8), 10_000)) * 7e4
    x = np.minimum(rate[None] * times[:, None], 4000.0)
    fit = fit_response(times, x, ceiling_counts=3990.0)
    assert np.max(np.abs(fit.h_pooled)) < 1e-3
    assert fit.window_counts[0] < 20 and fit.window_counts[1] > 3800
    rc = ratio_curve(times, x, ratio=4.0, ceiling_counts=3990.0)
    assert rc["ratio"] == pytest.approx(4.0)
    med = rc["median"][0][np.isfinite(rc["median"][0])]
    np.testing.assert_allclose(med, 1.0, atol=1e-6)


def test_gamma_camera_response_is_recovered():
    """A JPEG-like camera (codes = 255 (E t)^(1/2.2)): g(z) = ln(E t) = 2.2 ln z + const."""
    rng = np.random.default_rng(2)
    e = np.exp(rng.uniform(np.log(0.02), np.log(1.0), 30_000))
    times = np.array([1.0, 4.0, 16.0]) / 16
    z = np.clip(np.rint(255 * np.clip(e[None] * times[:, None], 0, 1) ** (1 / 2.2)), 0, 255)
    fit = fit_response(times, z, ceiling_counts=250, min_counts=3, gauge_counts=(64, 160))
    codes = np.arange(20, 240, dtype=float)
    g = fit.log_inverse_response(codes)
    expect = 2.2 * np.log(codes)
    err = (g - expect) - np.mean(g - expect)
    assert np.sqrt(np.mean(err**2)) < 0.02


def test_bad_inputs():
    with pytest.raises(BadInputError, match="linearity"):
        fit_response([0.001], np.ones((1, 10)))
    with pytest.raises(BadInputError, match="no signal"):
        fit_response([0.001, 0.002], np.zeros((2, 10)))


def test_contiguous_run_around_the_centre():
    ok = np.array([True, False, True, True, True, False, True])
    assert contiguous_run(ok, 3) == (2, 4)
    assert contiguous_run(ok, 2) == (2, 4)
    assert contiguous_run(ok, 1) is None
    assert contiguous_run(ok, 6) == (6, 6)
    assert contiguous_run(np.ones(4, bool), 0) == (0, 3)
