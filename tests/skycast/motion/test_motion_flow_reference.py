"""The dense methods' map scaling and textured-cell selection (seed section 4.3) equal their
plain formulations bit for bit: the in-place scaling of ``to_uint8_pair`` and the median of the
non-NaN cells in ``textured_cells`` are speed-ups only."""

import cv2
import numpy as np
import pytest
from motion_synth import shifted_pair

from skycast.motion.cloudmap import smooth_map
from skycast.motion.flow import textured_cells, to_uint8_pair


def _maps(n=128, seed=5):
    a, b = shifted_pair(n, 2.2, -1.4, seed=seed)
    yy, xx = np.mgrid[0:n, 0:n] - (n - 1) / 2
    out = np.hypot(xx, yy) > n / 2 - 2  # the map's circular view, NaN outside
    a[out] = np.nan
    b[out] = np.nan
    b[n // 4: n // 4 + 5, n // 2: n // 2 + 6] = np.nan  # a hole
    a, b = smooth_map(a, 1.0), smooth_map(b, 1.0)
    a[n // 2, n // 3] = np.inf  # a non-finite cell that is not NaN (np.nanmedian keeps it)
    return a, b


def reference_uint8_pair(a, b):
    fin = np.concatenate([a[np.isfinite(a)], b[np.isfinite(b)]])
    lo, med, hi = np.percentile(fin, [1, 50, 99])
    scale = 255.0 / (hi - lo) if hi > lo else 1.0

    def conv(x):
        x = np.where(np.isfinite(x), x, med)
        return np.clip((x - lo) * scale, 0, 255).astype(np.uint8)

    return conv(a), conv(b)


def reference_textured(a, quantile=0.6):
    ok = np.isfinite(a)
    e = max(3, min(a.shape) // 8)
    inner = cv2.erode(ok.astype(np.uint8), np.ones((2 * e + 1,) * 2, np.uint8)) > 0
    f = np.where(ok, a, np.float32(np.nanmedian(a)))
    f = cv2.GaussianBlur(f, (0, 0), 1.0)
    g = np.hypot(cv2.Sobel(f, cv2.CV_32F, 1, 0), cv2.Sobel(f, cv2.CV_32F, 0, 1))
    thr = np.quantile(g[inner], quantile)
    return inner & (g > max(thr, 1e-6))


@pytest.mark.parametrize("seed", [5, 6])
def test_uint8_pair_and_textured_cells_equal_their_plain_formulations(seed):
    a, b = _maps(seed=seed)
    assert np.isinf(a).any()  # the case holds a non-NaN, non-finite cell
    for got, ref in zip(to_uint8_pair(a, b), reference_uint8_pair(a, b), strict=True):
        assert 10 < np.unique(ref).size  # a spread of codes, not a flat image
        np.testing.assert_array_equal(got, ref)
    sel = textured_cells(a)
    assert 100 < sel.sum() < sel.size // 2
    np.testing.assert_array_equal(sel, reference_textured(a))


@pytest.mark.parametrize("method", ["dis", "farneback"])
def test_prepare_of_the_smoothed_map_equals_prepare_of_the_map(method):
    """The motion task smooths each map by one cell once, for the NCC vectors and for a dense
    method's ``prepare`` (called with ``smooth_cells=0``): the same prepared map, bit for bit,
    as ``prepare`` of the raw map with its default one-cell smoothing."""
    from skycast.motion.interface import get_method
    from skycast.tasks.motion import _default_of

    prepare = get_method(method).prepare
    assert _default_of(prepare, "smooth_cells") == 1.0
    a, _ = _maps(seed=7)
    got = prepare(smooth_map(a, 1.0), smooth_cells=0.0)
    assert np.isfinite(got).sum() > a.size // 2
    np.testing.assert_array_equal(got, prepare(a))
