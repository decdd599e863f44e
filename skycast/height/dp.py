"""Dynamic programming within each scanline (seed Algorithm 5, after Ohta and Kanade 1985).

For one rectified column, ``D(i, j)`` scores row ``i`` of image 1 against row ``j`` of image 2.
Algorithm 5 fills the running-maximum table

    M(i, j) = D(i, j) + max(M(i, j - 1), M(i - 1, j))

from the top-left corner and traces the maximum path back from the bottom-right corner, moving
to ``(i - 1, j)`` when ``M(i - 1, j) > M(i, j - 1)`` and to ``(i, j - 1)`` otherwise. The path
only moves down and right: the ordering constraint. Every path between the corners has the same
number of cells, so the sum has no length bias.

The table is evaluated on the diagonal band ``k_min <= j - i <= k_max`` of the column (the
physical height range, :func:`skycast.height.rectify.disparity_band`); the corners are the
band's top-left and bottom-right cells, so this is Algorithm 5 on the matrix with every cell
outside the band excluded. Inside the band, the score is

- the NCC of :mod:`skycast.height.ncc` where both rows are cloud (the seed matches cloud pixels
  only, section 5.3.6) and both windows are valid;
- 0 where either row is not cloud or a window is invalid (the grey rows and columns of the
  seed's figure 5.3: neutral; :func:`skycast.height.ncc.ncc_block` leaves those cells
  unscored);
- ``outside_score`` (default -1, the worst NCC) where the pair lies outside that pixel's own
  height band.

The table is summed in the volume's own units: an int16 volume (fixed point,
:data:`skycast.height.ncc.QUANT_SCALE`) exactly, in int64, so that two paths of equal score tie
exactly and the traceback's rule decides between them whatever the order of the additions;
a float volume in float64. One row of ``M`` is kept and updated in place, and the choice of
every cell is stored as a byte for the traceback.

For every row ``i`` on the path the kernel reports the best-scoring cell of the row's run of
path cells, the run length (a long run is a horizontal segment: an occlusion in image 1) and the
length of the path's run in that cell's column (a vertical segment: an occlusion in image 2),
which :mod:`skycast.height.filters` uses (section 5.4.1), and a sub-pixel offset from a parabola
through the scores at ``j - 1, j, j + 1``.

References
----------
Urquhart, B. (2014), section 5.3.6, Algorithm 5.
Ohta, Y., Kanade, T. (1985). Stereo by intra- and inter-scanline search using dynamic
programming. IEEE TPAMI 7(2), 139-154. doi:10.1109/TPAMI.1985.4767639
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["match_block", "ScanlineMatches"]


@njit(cache=True)
def _value(vol, cb, i, q, scale, sentinel):
    """Score of a volume cell: float NCC, or int16 x scale; 0 where not scored."""
    raw = vol[cb, i, q]
    if raw != raw or raw == sentinel:
        return 0.0
    return raw * scale


@njit(cache=True)
def _score(vol, cb, i, kk_vol, klo_i, khi_i, k, outside, scale, sentinel):
    if k < klo_i or k > khi_i:
        return outside
    if kk_vol < 0 or kk_vol >= vol.shape[2]:
        return 0.0
    return _value(vol, cb, i, kk_vol, scale, sentinel)


@njit(cache=True, inline="always")
def _cell(vrow, q, nv, sentinel, zero):  # pragma: no cover - compiled
    """Score of a volume cell in accumulator units, 0 where not scored."""
    if q < 0 or q >= nv:
        return zero
    r = vrow[q]
    return zero if (r != r or r == sentinel) else r


@njit(cache=True, inline="always")
def _chain_const(row, drow, left, d):  # pragma: no cover - compiled
    """Cells of constant score d along a row of M: ``row[t] = d + max(row[t - 1] (this row),
    row[t + 1] (the previous row))``, ``drow[t] = 1`` where the previous row's is larger."""
    for t in range(drow.shape[0]):
        up = row[t + 1]
        drow[t] = up > left
        left = d + max(up, left)
        row[t] = left
    return left


@njit(cache=True, inline="always")
def _chain_vol(raw, row, drow, left, sentinel, zero):  # pragma: no cover - compiled
    """As :func:`_chain_const` with the scores of a volume row (0 where not scored)."""
    for t in range(drow.shape[0]):
        r = raw[t]
        d = zero if (r != r or r == sentinel) else r
        up = row[t + 1]
        drow[t] = up > left
        left = d + max(up, left)
        row[t] = left
    return left


@njit(cache=True)
def _match_block(vol, kmin_vol, klo, khi, c0, acc, outside_f, scale, sentinel, jbest, sub,
                 score, hrun, vrun):  # pragma: no cover - compiled
    """Algorithm 5 on the block's columns; ``acc`` holds, in the accumulator's type (int64
    for int16 volumes, float64 otherwise), the score of a cell not scored (0), the value of
    an unreachable cell and ``outside`` (the fixed-point outside score); ``outside_f`` is the
    outside score as a float for the reported scores."""
    nb, m, _ = vol.shape
    nk_max = 2
    for cb in range(nb):
        lo = 1 << 30
        hi = -(1 << 30)
        for i in range(m):
            if klo[i, c0 + cb] <= khi[i, c0 + cb]:
                lo = min(lo, klo[i, c0 + cb])
                hi = max(hi, khi[i, c0 + cb])
        if hi - lo + 1 > nk_max:
            nk_max = hi - lo + 1
    prev = np.empty(nk_max + 1, acc.dtype)  # one row of M, updated in place
    zero = acc[0]
    neg = acc[1]
    outside = acc[2]
    dec = np.zeros((m, nk_max), np.uint8)  # 1: the path comes from above, 0: from the left
    pi = np.empty(2 * m + 2, np.int64)
    pj = np.empty(2 * m + 2, np.int64)
    colrun = np.zeros(m, np.int64)
    for cb in range(nb):
        c = c0 + cb
        for i in range(m):
            jbest[i, c] = -1
            sub[i, c] = 0.0
            score[i, c] = np.nan
            hrun[i, c] = 0
            vrun[i, c] = 0
        # the column's band of shifts
        kc_lo = 1 << 30
        kc_hi = -(1 << 30)
        for i in range(m):
            if klo[i, c] <= khi[i, c]:
                kc_lo = min(kc_lo, klo[i, c])
                kc_hi = max(kc_hi, khi[i, c])
        if kc_lo > kc_hi:
            continue
        if kc_hi - kc_lo < 1:
            kc_hi = kc_lo + 1
        nk = kc_hi - kc_lo + 1
        if kc_hi >= 0:
            i_s = 0
            j_s = max(0, kc_lo)
        else:
            i_s = -kc_hi
            j_s = 0
        if kc_lo <= 0:
            i_e = m - 1
            j_e = min(m - 1, m - 1 + kc_hi)
        else:
            i_e = m - 1 - kc_lo
            j_e = m - 1
        if i_s > i_e or j_s > j_e or i_s >= m or j_s >= m or i_e < 0 or j_e < 0:
            continue
        # forward pass, row by row, j increasing within the row; only the previous row of M
        # is kept, and the choice of every cell (the comparison the traceback makes)
        nv = vol.shape[2]
        shift = kc_lo - kmin_vol
        for kk in range(nk + 1):
            prev[kk] = neg
        for i in range(i_s, i_e + 1):
            kk_a = max(0, j_s - i - kc_lo)  # the row's cells inside [j_s, j_e]
            kk_b = min(nk - 1, j_e - i - kc_lo)
            band_a = max(klo[i, c] - kc_lo, kk_a)  # the pixel's own height band
            band_b = min(khi[i, c] - kc_lo, kk_b)
            # M(i, j) = D(i, j) + max(M(i, j - 1), M(i - 1, j)), in place: prev[kk + 1] still
            # holds M(i - 1, j) of the cell kk when it is reached. Segments of the row: outside
            # the pixel's band, not scored, scored, not scored, outside.
            left = neg
            t0 = kk_a
            if i == i_s:
                if kk_a < band_a or kk_a > band_b:
                    left = outside
                else:
                    q = kk_a + shift
                    left = _cell(vol[cb, i], q, nv, sentinel, zero)
                prev[kk_a] = left
                dec[i, kk_a] = 0
                t0 = kk_a + 1
            ba = max(band_a, t0)
            bb = band_b
            if ba > bb:  # no cell of the band in the row
                left = _chain_const(prev[t0:kk_b + 2], dec[i, t0:kk_b + 1], left, outside)
            else:
                left = _chain_const(prev[t0:ba + 1], dec[i, t0:ba], left, outside)
                qa = min(max(ba, -shift), bb + 1)
                qb = max(min(bb, nv - 1 - shift), qa - 1)
                left = _chain_const(prev[ba:qa + 1], dec[i, ba:qa], left, zero)
                left = _chain_vol(vol[cb, i, qa + shift:qb + shift + 1], prev[qa:qb + 2],
                                  dec[i, qa:qb + 1], left, sentinel, zero)
                left = _chain_const(prev[qb + 1:bb + 2], dec[i, qb + 1:bb + 1], left, zero)
                left = _chain_const(prev[bb + 1:kk_b + 2], dec[i, bb + 1:kk_b + 1], left, outside)
            prev[kk_b + 1] = neg
            if kk_a >= 1:
                prev[kk_a - 1] = neg
        if prev[j_e - i_e - kc_lo] < neg // 2:
            continue
        # backward pass (Algorithm 5 step 2): collect the path cells
        i = i_e
        j = j_e
        q = 0
        while True:
            pi[q] = i
            pj[q] = j
            q += 1
            if i == i_s and j == j_s:
                break
            if dec[i, j - i - kc_lo] == 1:
                i -= 1
            else:
                j -= 1
        # runs: path cells per row (horizontal) and per column (vertical)
        colrun[:] = 0
        for t in range(q):
            colrun[pj[t]] += 1
        t = 0
        while t < q:
            i = pi[t]
            u = t
            bj = -1
            bs = -1e30
            while u < q and pi[u] == i:
                j = pj[u]
                k = j - i
                d = _score(vol, cb, i, k - kmin_vol, klo[i, c], khi[i, c], k, outside_f, scale,
                           sentinel)
                if d > bs:
                    bs = d
                    bj = j
                u += 1
            hrun[i, c] = u - t
            jbest[i, c] = bj
            vrun[i, c] = colrun[bj]
            k = bj - i
            kkv = k - kmin_vol
            if k >= klo[i, c] and k <= khi[i, c] and kkv >= 0 and kkv < vol.shape[2]:
                score[i, c] = _value(vol, cb, i, kkv, scale, sentinel)
                if kkv - 1 >= 0 and kkv + 1 < vol.shape[2] and k - 1 >= klo[i, c] and \
                        k + 1 <= khi[i, c]:
                    a = _value(vol, cb, i, kkv - 1, scale, sentinel)
                    b = _value(vol, cb, i, kkv, scale, sentinel)
                    e = _value(vol, cb, i, kkv + 1, scale, sentinel)
                    den = a - 2.0 * b + e
                    # exactly 0: a neighbour that was not scored
                    if not (a == 0.0 or e == 0.0) and den < 0:
                        off = 0.5 * (a - e) / den
                        if off > 0.5:
                            off = 0.5
                        if off < -0.5:
                            off = -0.5
                        sub[i, c] = off
            t = u




class ScanlineMatches:
    """Per-pixel output of the scanline dynamic programming over a whole image.

    Attributes (all (M, N))
    ----------
    j : int32, matched row of image 2 (-1: none)
    subpixel : float32, parabola offset added to ``j`` [px]
    score : float32, NCC of the match (NaN: no score)
    hrun, vrun : int32, horizontal and vertical run lengths of the path at the match
    """

    def __init__(self, m: int, n: int):
        self.j = np.full((m, n), -1, np.int32)
        self.subpixel = np.zeros((m, n), np.float32)
        self.score = np.full((m, n), np.nan, np.float32)
        self.hrun = np.zeros((m, n), np.int32)
        self.vrun = np.zeros((m, n), np.int32)

    @property
    def row2(self) -> np.ndarray:
        """Sub-pixel matched row of image 2 (NaN: none), float64 (M, N)."""
        return np.where(self.j >= 0, self.j + self.subpixel.astype(float), np.nan)


def match_block(volume: np.ndarray, kmin: int, k_lo: np.ndarray, k_hi: np.ndarray, c0: int,
                out: ScanlineMatches, *, outside_score: float = -1.0) -> None:
    """Run Algorithm 5 on the columns ``c0 .. c0 + volume.shape[0] - 1`` (results into ``out``).

    Parameters
    ----------
    volume : ndarray (B, M, K) float32 or int16, NCC scores ``volume[c - c0, i, k - kmin]``
        (:func:`skycast.height.ncc.ncc_block`; int16: fixed point x
        :data:`skycast.height.ncc.QUANT_SCALE`), 0, NaN or the int16 sentinel where a cell is
        not scored (a pixel that is not cloud, an invalid window).
    kmin : int
    k_lo, k_hi : ndarray (M, N) int, per-pixel band of shifts.
    c0 : int
        First column of the block.
    out : ScanlineMatches
        Filled in place for the block's columns.
    outside_score : float
        Score of cells outside a pixel's own height band.
    """
    from skycast.height.ncc import QUANT_SCALE, QUANT_SENTINEL

    vol = np.ascontiguousarray(volume)
    if vol.dtype == np.int16:
        scale, sentinel = 1.0 / QUANT_SCALE, float(QUANT_SENTINEL)
        # exact integer path sums: 0, "minus infinity", the outside score in fixed point
        acc = np.array([0, -(1 << 40), int(np.floor(outside_score * QUANT_SCALE + 0.5))],
                       np.int64)
    else:
        vol = vol.astype(np.float32, copy=False)
        scale, sentinel = 1.0, np.nan
        acc = np.array([0.0, -1e30, float(outside_score)])
    _match_block(vol, int(kmin), k_lo.astype(np.int64), k_hi.astype(np.int64), int(c0), acc,
                 float(outside_score), scale, sentinel, out.j, out.subpixel, out.score,
                 out.hrun, out.vrun)
