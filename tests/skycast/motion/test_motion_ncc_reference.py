"""The NCC vectors (seed section 4.3) screened all at once equal the tile-by-tile reference.

:func:`skycast.motion.ncc.ncc_vectors` screens every tile from summed-area tables before
correlating the rest; the reference below is the plain per-tile procedure of the module
docstring (count the finite cells of tile and window, test the filled tile's standard deviation
against the texture bound, fill, correlate, parabolic sub-cell peak). Both must give the same
vectors, bit for bit, on maps with a NaN rim, holes and flat (textureless) areas.
"""

import math

import numpy as np
import pytest
from motion_synth import shifted_pair

from skycast.motion.cloudmap import smooth_map
from skycast.motion.ncc import FLAG_SEARCH_EDGE, ncc_vectors


def _fill(x):
    ok = np.isfinite(x)
    if ok.all():
        return x
    if not ok.any():
        return np.zeros_like(x)
    out = x.copy()
    out[~ok] = x[ok].mean()
    return out


def _subcell(c_m, c_0, c_p):
    den = c_m - 2.0 * c_0 + c_p
    if not math.isfinite(den) or den >= 0:
        return 0.0
    return min(max(float(0.5 * (c_m - c_p) / den), -0.5), 0.5)


def reference_ncc(a, b, dt_s, spacing_m, tile_px=16, step_px=None, max_speed_ms=40.0,
                  min_valid_fraction=0.9, min_texture=0.08):
    """(n_tiles, rows of (row, col, d_row, d_col, corr, flag)) tile by tile."""
    import cv2

    a = np.asarray(a, np.float32)
    b = np.asarray(b, np.float32)
    t, step = tile_px, step_px or tile_px
    r = max(2, int(np.ceil(max_speed_ms * dt_s / spacing_m)))
    p5, p95 = np.percentile(a[np.isfinite(a)], [5, 95])
    std_min = max(min_texture * float(p95 - p5), 1e-6)
    ny, nx = a.shape
    n_tiles, rows = 0, []
    for r0 in range(0, ny - t + 1, step):
        for c0 in range(0, nx - t + 1, step):
            n_tiles += 1
            tile = a[r0:r0 + t, c0:c0 + t]
            if np.isfinite(tile).mean() < min_valid_fraction:
                continue
            tile = _fill(tile)
            if float(tile.std()) < std_min:
                continue
            wr0, wc0 = max(0, r0 - r), max(0, c0 - r)
            win = b[wr0:min(ny, r0 + t + r), wc0:min(nx, c0 + t + r)]
            if np.isfinite(win).mean() < min_valid_fraction or min(win.shape) < t + 2:
                continue
            res = np.nan_to_num(cv2.matchTemplate(_fill(win), tile, cv2.TM_CCOEFF_NORMED),
                                nan=-1.0)
            pr, pc = np.unravel_index(int(np.argmax(res)), res.shape)
            c = float(res[pr, pc])
            dr, dc = wr0 + pr - r0, wc0 + pc - c0
            flag = FLAG_SEARCH_EDGE if abs(dr) >= r or abs(dc) >= r else 0
            fr = fc = 0.0
            if 0 < pr < res.shape[0] - 1:
                fr = _subcell(res[pr - 1, pc], c, res[pr + 1, pc])
            else:
                flag |= FLAG_SEARCH_EDGE
            if 0 < pc < res.shape[1] - 1:
                fc = _subcell(res[pr, pc - 1], c, res[pr, pc + 1])
            else:
                flag |= FLAG_SEARCH_EDGE
            rows.append((r0 + (t - 1) / 2, c0 + (t - 1) / 2, dr + fr, dc + fc, c, flag))
    return n_tiles, rows


def _view_maps(n, seed):
    a, b = shifted_pair(n, 2.6, -1.7, seed=seed)
    yy, xx = np.mgrid[0:n, 0:n] - (n - 1) / 2
    out = np.hypot(xx, yy) > n / 2 - 3  # the cloud map's circular view, NaN outside
    a[out] = np.nan
    b[out] = np.nan
    b[n // 3: n // 3 + 7, n // 4: n // 4 + 9] = np.nan  # a hole (a masked sun, say)
    a[: n // 5, n // 2:] = np.nanmean(a)  # flat: below the texture bound
    return smooth_map(a, 1.0), smooth_map(b, 1.0)


@pytest.mark.parametrize("seed,kw", [(1, {"step_px": 8}), (2, {}),
                                     (3, {"step_px": 8, "tile_px": 12, "min_texture": 0.3}),
                                     (4, {"step_px": 8, "min_valid_fraction": 0.5})])
def test_ncc_vectors_equal_the_tile_by_tile_reference(seed, kw):
    a, b = _view_maps(160, seed)
    n_ref, rows = reference_ncc(a, b, 30.0, 50.0, **kw)
    vec = ncc_vectors(a, b, 30.0, spacing_m=50.0, **kw)
    assert len(rows) >= 5  # the case has work in it
    assert vec.n_tiles == n_ref and len(vec) == len(rows)
    ref = np.array(rows)
    got = np.stack([vec.row, vec.col, vec.d_row, vec.d_col, vec.corr, vec.flags], axis=1)
    np.testing.assert_array_equal(got, ref)


def test_vectorised_subcell_equals_the_scalar_parabola():
    """The sub-cell peak offsets of all tiles at once (float32 arithmetic of the correlation
    surface) equal the per-tile parabola of the reference above, bit for bit, including flat
    (den = 0), upward-opening (den > 0) and rim (NaN neighbour) cases."""
    from skycast.motion.ncc import _subcells

    rng = np.random.default_rng(7)
    c0 = rng.uniform(-1, 1, 4000).astype(np.float32)
    cm = (c0 - rng.uniform(-0.3, 0.5, c0.size)).astype(np.float32)
    cp = (c0 - rng.uniform(-0.3, 0.5, c0.size)).astype(np.float32)
    cm[:50] = cp[:50] = c0[:50]  # den = 0
    cm[50:60] = np.nan  # a peak on the surface's rim: no step
    got = _subcells(cm, c0, cp)
    ref = [0.0 if np.isnan(m) else _subcell(m, float(z), p)
           for m, z, p in zip(cm, c0, cp, strict=True)]
    assert (got != 0).sum() > 1000 and (got == 0).sum() >= 60  # both branches are exercised
    np.testing.assert_array_equal(got, np.array(ref))
