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


def _brute_volume(a, b, ok1, ok2, need1, need2, k_lo, k_hi, c0, c1, kmin, kmax, h, min_std):
    """The score volume cell by cell: NCC of the two windows (two-pass, float64), NaN where the
    kernel must not score (outside the band, a window off the image, on an invalid pixel or
    flatter than ``min_std``, a pixel not needed)."""
    m, n = a.shape
    out = np.full((c1 - c0, m, kmax - kmin + 1), np.nan)

    def window(img, ok, r, c):
        if r < h or r >= m - h or c < h or c >= n - h:
            return None
        if not ok[r - h:r + h + 1, c - h:c + h + 1].all():
            return None
        w = img[r - h:r + h + 1, c - h:c + h + 1].ravel()
        w = w - w.mean()
        return w if np.sqrt(np.mean(w * w)) >= min_std else None

    for c in range(c0, c1):
        for i in range(m):
            wa = window(a, ok1, i, c) if need1[i, c] else None
            if wa is None:
                continue
            for k in range(max(kmin, k_lo[i, c]), min(kmax, k_hi[i, c]) + 1):
                j = i + k
                if not 0 <= j < m or not need2[j, c]:
                    continue
                wb = window(b, ok2, j, c)
                if wb is not None:
                    out[c - c0, i, k - kmin] = wa @ wb / np.sqrt((wa @ wa) * (wb @ wb))
    return out


def _kernel_case(low_contrast: bool):
    m, n, h = 64, 56, 4
    rng = np.random.default_rng(11)
    t1 = _texture(m + 20, n, 4, scale=2.0)
    if low_contrast:  # log intensities: a bright, nearly flat cloud deck seen by both cameras
        a = 5.0 + 0.02 * t1[10:10 + m] / t1.std()
        b = 3.0 + 0.015 * t1[4:4 + m] / t1.std() + 0.002 * rng.standard_normal((m, n))
        min_std = 0.01
    else:
        a = t1[10:10 + m] + 2.0
        b = 0.8 * t1[4:4 + m] - 1.0 + 0.2 * rng.standard_normal((m, n))
        min_std = 1e-6
    ok1 = np.ones((m, n), bool)
    ok2 = np.ones((m, n), bool)
    ok1[30:33, 20:24] = False  # invalid patches: windows touching them are not scored
    ok2[12:14, 40:42] = False
    need1 = rng.uniform(size=(m, n)) > 0.2  # the cloud pixels
    need2 = rng.uniform(size=(m, n)) > 0.2
    k_lo = np.full((m, n), -5, np.int32) + (np.arange(m)[:, None] // 20)
    k_hi = np.full((m, n), 12, np.int32)
    k_hi[:, 30:] = 3  # narrower bands in some columns
    k_lo[:, 50:] = 20  # and an empty band
    return a, b, ok1, ok2, need1, need2, k_lo, k_hi, h, min_std


@pytest.mark.parametrize("low_contrast", [False, True])
@pytest.mark.parametrize("c0, c1", [(0, 56), (9, 31)])
def test_ncc_block_equals_brute_force_ncc(low_contrast, c0, c1):
    """The running-sum kernel against the NCC of every window pair computed directly, to 1e-6:
    a block at the image edges and one inside; a textured pair, and a low-contrast pair (log
    intensities near 5 and 3 with window standard deviations of 0.01-0.02, the regime where
    sums of squares minus squared sums lose precision). Both the float32 and the int16 volume
    (fixed point: within half a step of the exact score)."""
    from skycast.height.ncc import QUANT_SCALE, ncc_block, prepare_ncc

    a, b, ok1, ok2, need1, need2, k_lo, k_hi, h, min_std = _kernel_case(low_contrast)
    prep = prepare_ncc(a, b, ok1, ok2, window=2 * h + 1, min_std=min_std, need1=need1,
                       need2=need2)
    vol, kmin = ncc_block(prep, k_lo, k_hi, c0, c1)
    band = k_lo[:, c0:c1] <= k_hi[:, c0:c1]
    kmax = int(k_hi[:, c0:c1][band].max())
    assert kmin == int(k_lo[:, c0:c1][band].min()) and vol.shape[2] == kmax - kmin + 1
    ref = _brute_volume(a, b, ok1, ok2, need1, need2, k_lo, k_hi, c0, c1, kmin, kmax, h,
                        min_std)
    scored = np.isfinite(ref)
    assert scored.sum() > 2000
    assert np.array_equal(np.isfinite(vol), scored)
    assert np.max(np.abs(vol[scored] - ref[scored])) <= 1e-6
    q, kq = ncc_block(prep, k_lo, k_hi, c0, c1, unscored=0.0, quantize=True)
    assert q.dtype == np.int16 and kq == kmin
    assert np.all(q[~scored] == 0)
    err = np.abs(q[scored] - ref[scored] * QUANT_SCALE)
    assert err.max() <= 0.5 + 1e-6 * QUANT_SCALE


@pytest.mark.parametrize("seed", [13, 20, 30])
def test_int16_dp_breaks_exact_ties_as_algorithm_5(seed):
    """With int16 scores the path sums are exact integers, so equal sums are real ties and the
    rule of Algorithm 5 (up only when strictly larger) decides them, as in the reference run
    on the same integers. (Summing the scores as float64 multiples of 1 / 32767 instead turns
    some of these ties into rounding noise: on these seeds that took other paths.)"""
    rng = np.random.default_rng(seed)
    m = 45
    D = rng.integers(-2, 3, (m, m)) * 1000  # few distinct scores: many tied paths
    vol = np.full((1, m, 2 * m - 1), -32768, np.int16)
    for i in range(m):
        for j in range(m):
            vol[0, i, j - i + m - 1] = D[i, j]
    k_lo = np.full((m, 1), -(m - 1), np.int32)
    k_hi = np.full((m, 1), m - 1, np.int32)
    out = ScanlineMatches(m, 1)
    match_block(vol, -(m - 1), k_lo, k_hi, 0, out)
    ref = _alg5_reference(D.astype(float))  # integers: exact in float64
    for i in range(m):
        js = np.flatnonzero(ref[i])
        assert out.hrun[i, 0] == js.size
        best = js[::-1][np.argmax(D[i, js[::-1]])]  # the row's best cell, the last among equals
        assert out.j[i, 0] == best
        assert out.vrun[i, 0] == ref[:, best].sum()
