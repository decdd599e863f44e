"""NCC score volume (section 5.3.6) and scanline dynamic programming (Algorithm 5)."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.height.dp import ScanlineMatches, match_block
from skycast.height.filters import expected_slope, segment_filter
from skycast.height.ncc import ncc_volume, window_stats


def _texture(m, n, seed=0, scale=3.0):
    import cv2

    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.standard_normal((m, n)), (0, 0), scale)


def _ncc_brute(a, b, i, j, c, h):
    wa = a[i - h:i + h + 1, c - h:c + h + 1].ravel()
    wb = b[j - h:j + h + 1, c - h:c + h + 1].ravel()
    wa = wa - wa.mean()
    wb = wb - wb.mean()
    return float(wa @ wb / np.sqrt((wa @ wa) * (wb @ wb)))


def test_ncc_volume_matches_brute_force():
    m, n, h = 90, 70, 5
    a = _texture(m, n, 1) + 3.0
    b = _texture(m, n, 2) * 0.5 + 0.7 * a
    ok = np.ones((m, n), bool)
    ok[40:44, 30:33] = False  # an invalid patch: windows touching it are not scored
    k_lo = np.full((m, n), -6, np.int32)
    k_hi = np.full((m, n), 9, np.int32)
    k_hi[:, :10] = 2  # a narrower band in some columns
    vol, kmin = ncc_volume(a, b, ok, np.ones((m, n), bool), k_lo, k_hi, window=2 * h + 1,
                           min_std=1e-6)
    assert vol.shape == (n, m, 16) and kmin == -6
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(300):
        i, c, k = rng.integers(0, m), rng.integers(0, n), rng.integers(-6, 10)
        v = vol[c, i, k - kmin]
        inside = h <= i < m - h and h <= c < n - h and h <= i + k < m - h
        touches = inside and not ok[i - h:i + h + 1, c - h:c + h + 1].all()
        if not inside or touches or k > k_hi[i, c]:
            assert np.isnan(v)
            continue
        assert v == pytest.approx(_ncc_brute(a, b, i, i + k, c, h), abs=2e-5)
        checked += 1
    assert checked > 100


def test_ncc_peaks_at_the_true_shift_and_ignores_flat_windows():
    m, n = 120, 60
    a = _texture(m, n, 3)
    shift = 7
    b = np.roll(a, shift, axis=0) * 2.0 + 5.0  # gain and offset: NCC is invariant
    ok = np.ones((m, n), bool)
    k_lo = np.full((m, n), -3, np.int32)
    k_hi = np.full((m, n), 15, np.int32)
    vol, kmin = ncc_volume(a, b, ok, ok, k_lo, k_hi, window=15, min_std=1e-6)
    best = np.nanargmax(np.where(np.isnan(vol), -2, vol), axis=2) + kmin
    inner = best[20:40, 20:90]  # (column, row) away from the borders
    assert np.all(inner == shift)
    flat = np.zeros((m, n))
    s = window_stats(flat, ok, window=15, min_std=1e-3)
    assert not s[2].any()


def _alg5_reference(D):
    """Algorithm 5 on a full score matrix, as printed (0-based)."""
    n, m = D.shape
    M = np.empty_like(D)
    M[0, 0] = D[0, 0]
    for j in range(1, m):
        M[0, j] = D[0, j] + M[0, j - 1]
    for i in range(1, n):
        M[i, 0] = D[i, 0] + M[i - 1, 0]
        for j in range(1, m):
            M[i, j] = D[i, j] + max(M[i, j - 1], M[i - 1, j])
    path = np.zeros_like(D, bool)
    i, j = n - 1, m - 1
    while True:
        path[i, j] = True
        if i == 0 and j == 0:
            break
        if i > 0 and (j == 0 or M[i - 1, j] > M[i, j - 1]):
            i -= 1
        else:
            j -= 1
    return path


def test_dp_follows_algorithm_5_on_a_full_band():
    rng = np.random.default_rng(5)
    m = 40
    # a monotone correspondence j(i) with a jump (an occlusion) and noise elsewhere
    j_true = np.clip(np.r_[np.arange(0, 20) + 3, np.arange(20, 40) + 9], 0, m - 1)
    D = rng.uniform(-0.3, 0.3, (m, m))
    D[np.arange(m), j_true] = 0.95
    vol = np.full((1, m, 2 * m - 1), np.nan, np.float32)
    for i in range(m):
        for j in range(m):
            vol[0, i, j - i + m - 1] = D[i, j]
    k_lo = np.full((m, 1), -(m - 1), np.int32)
    k_hi = np.full((m, 1), m - 1, np.int32)
    out = ScanlineMatches(m, 1)
    match_block(vol, -(m - 1), k_lo, k_hi, 0, out)
    ref = _alg5_reference(D.astype(np.float32).astype(float))
    for i in range(m):
        js = np.flatnonzero(ref[i])
        assert out.hrun[i, 0] == js.size
        assert out.j[i, 0] == js[np.argmax(D[i, js])]
    rows_ok = np.abs(out.j[:, 0] - j_true) == 0
    assert rows_ok.mean() > 0.9


def test_dp_band_limits_and_segment_filter():
    """A column whose true shift is 12 everywhere except a stretch that image 2 does not show
    (occluded): matches follow the shift, the occlusion shows as a long segment and is
    filtered out (section 5.4.1)."""
    m = 150
    a = _texture(m, 50, 7)[:, 25]
    b = np.empty(m)
    b[12:] = a[:-12]
    b[:12] = 0.0
    rng = np.random.default_rng(2)
    b[70:90] = rng.standard_normal(20) * a.std()  # image 2 sees something else here
    img1 = np.repeat(a[:, None], 30, axis=1)
    img2 = np.repeat(b[:, None], 30, axis=1)
    ok = np.ones((m, 30), bool)
    k_lo = np.full((m, 30), 0, np.int32)
    k_hi = np.full((m, 30), 30, np.int32)
    vol, kmin = ncc_volume(img1, img2, ok, ok, k_lo, k_hi, window=9, min_std=1e-6)
    out = ScanlineMatches(m, 30)
    match_block(vol, kmin, k_lo, k_hi, 0, out)
    c = 15
    good = slice(10, 50)  # windows of rows 50+ reach the replaced stretch of image 2
    assert np.all(out.j[good, c] - np.arange(m)[good] == 12)
    assert np.all(np.abs(out.subpixel[good, c]) <= 0.5)
    keep = segment_filter(out, expected_slope(np.full((m, 30), 12.0)), margin=1, min_score=0.5)
    assert keep[good, c].all()
    assert not keep[62:86, c].all()  # the occluded stretch loses matches
