"""Normalised cross-correlation score volume along rectified columns (seed section 5.3.6).

For rectified pseudo-images whose epipolar lines are the same columns, the matching score of
row ``i`` of image 1 and row ``j = i + k`` of image 2 in column ``c`` is the normalised cross
correlation (Lewis 1995) of the 41 x 41 windows centred there:

    D(i, c, k) = (S12 / n - mu1 mu2) / (sigma1 sigma2)

with the window means and standard deviations of each image computed once (box filters,
:func:`window_stats`, OpenCV ``boxFilter``), so that only the window sums of products ``S12``
depend on the shift. Those come from running sums in one compiled pass (numba) down the rows
of a block of columns: for every column of the block and its half-window halo, a vector over
the shifts holds the sum of ``I1(r, c) I2(r + k, c)`` over the window's rows, updated by the
row entering and the row leaving the window; a second vector, updated by the column entering
and the column leaving the window, gives ``S12`` along the row of the block. Image 2 and its
statistics are stored transposed, so every inner loop runs over contiguous shifts and is
vectorised. The cost is O(M N K), independent of the window size, with no loop over pixels in
Python. Sums and products are float64 (the float32 pseudo-images, centred, are exact in
float64); the scores are stored as float32 or int16 fixed point.

Only shifts inside the physical band of each pixel (``k_lo .. k_hi``, from the cloud height
search range, :func:`skycast.height.rectify.disparity_band`) are scored; other cells are NaN,
as are windows touching an invalid pixel or the image border, and windows whose standard
deviation is below ``min_std`` (no texture to match).

References
----------
Urquhart, B. (2014), section 5.3.6 (41 x 41 NCC window, section 5.4.1).
Lewis, J. P. (1995). Fast normalized cross-correlation. Vision Interface 95, 120-123.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["window_stats", "NccInputs", "prepare_ncc", "ncc_volume", "ncc_block",
           "DEFAULT_WINDOW", "QUANT_SCALE", "QUANT_SENTINEL"]

DEFAULT_WINDOW = 41
"""Window side of the seed's matching metric [px] (section 5.4.1)."""
QUANT_SCALE = 32767.0
"""int16 volumes hold round(NCC x QUANT_SCALE)."""
QUANT_SENTINEL = -32768
"""int16 value of a cell that was not scored (a NaN in float volumes)."""


def window_stats(img: np.ndarray, valid: np.ndarray, *, window: int = DEFAULT_WINDOW,
                 min_std: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window mean, inverse standard deviation and validity by box filters.

    Parameters
    ----------
    img : ndarray (M, N) float
        Matching image (invalid pixels may hold anything).
    valid : ndarray (M, N) bool
    window : int
        Odd window side [px].
    min_std : float
        Windows with a smaller standard deviation are invalid (no texture) [image units].

    Returns
    -------
    mean, inv_std : ndarray (M, N) float64
    ok : ndarray (M, N) bool, the whole window lies inside the image on valid pixels and its
        standard deviation reaches ``min_std``
    """
    import cv2

    if window % 2 != 1 or window < 3:
        raise ValueError(f"window must be odd and >= 3, got {window}")
    h = window // 2
    v = valid.astype(np.float64)
    x = np.where(valid, img, 0.0).astype(np.float64)
    pad = ((h, h), (h, h))
    k = (window, window)
    # zero padding: windows reaching outside the image see invalid pixels
    vp = cv2.boxFilter(np.pad(v, pad), -1, k, normalize=True, borderType=cv2.BORDER_CONSTANT)
    mp = cv2.boxFilter(np.pad(x, pad), -1, k, normalize=True, borderType=cv2.BORDER_CONSTANT)
    qp = cv2.boxFilter(np.pad(x * x, pad), -1, k, normalize=True,
                       borderType=cv2.BORDER_CONSTANT)
    sl = (slice(h, -h), slice(h, -h))
    frac, mean, msq = vp[sl], mp[sl], qp[sl]
    var = np.maximum(msq - mean * mean, 0.0)
    std = np.sqrt(var)
    ok = (frac > 1.0 - 0.5 / (window * window)) & (std >= min_std)
    inv = np.where(ok, 1.0 / np.where(std > 0, std, 1.0), 0.0)
    return mean, inv, ok


@njit(cache=True, inline="always")
def _axpy(dst, src, s):  # pragma: no cover - compiled
    for t in range(dst.shape[0]):
        dst[t] += s * src[t]


@njit(cache=True, inline="always")
def _axpby(dst, src1, s1, src2, s2):  # pragma: no cover - compiled
    for t in range(dst.shape[0]):
        dst[t] += s1 * src1[t] - s2 * src2[t]


@njit(cache=True, inline="always")
def _add(dst, src):  # pragma: no cover - compiled
    for t in range(dst.shape[0]):
        dst[t] += src[t]


@njit(cache=True, inline="always")
def _add_sub(dst, src1, src2):  # pragma: no cover - compiled
    for t in range(dst.shape[0]):
        dst[t] += src1[t] - src2[t]


@njit(cache=True, inline="always")
def _sub(dst, src):  # pragma: no cover - compiled
    for t in range(dst.shape[0]):
        dst[t] -= src[t]


@njit(cache=True, inline="always")
def _column_step(cs, col, av, bv, ra, rb, kmin, m):  # pragma: no cover - compiled
    """Window rows of one column: ``cs[kk] += av col[ra + k] - bv col[rb + k]`` (``k = kmin +
    kk``), each term only where its row of image 2 lies in the image (``rb < ra``; ``rb < 0``:
    nothing leaves)."""
    nk = cs.shape[0]
    ka = max(0, -ra - kmin)  # shifts whose row ra + k of image 2 exists
    kb = min(nk - 1, m - 1 - ra - kmin)
    if rb >= 0:
        qa = max(0, -rb - kmin)
        qb = min(nk - 1, m - 1 - rb - kmin)
    else:
        qa = nk
        qb = nk - 1
    ba = ra + kmin
    bb = rb + kmin
    oa = max(ka, qa)  # both terms (ka <= qa and kb <= qb)
    ob = min(kb, qb)
    if oa <= ob:
        if ka < oa:
            _axpy(cs[ka:oa], col[ba + ka:ba + oa], av)
        _axpby(cs[oa:ob + 1], col[ba + oa:ba + ob + 1], av, col[bb + oa:bb + ob + 1], bv)
        if ob < qb:
            _axpy(cs[ob + 1:qb + 1], col[bb + ob + 1:bb + qb + 1], -bv)
    else:
        if ka <= kb:
            _axpy(cs[ka:kb + 1], col[ba + ka:ba + kb + 1], av)
        if qa <= qb:
            _axpy(cs[qa:qb + 1], col[bb + qa:bb + qb + 1], -bv)


@njit(cache=True, inline="always")
def _scores_int16(o, s12, a1, b1, a2, b2, need2, unscored):  # pragma: no cover - compiled
    for t in range(o.shape[0]):
        v = min(max(s12[t] * a1 * a2[t] - b1 * b2[t], -1.0), 1.0) * 32767.0
        q = np.int16(np.int32(v + 32768.5) - 32768)  # round half up
        o[t] = q if need2[t] else unscored


@njit(cache=True, inline="always")
def _scores_float(o, s12, a1, b1, a2, b2, need2, unscored):  # pragma: no cover - compiled
    for t in range(o.shape[0]):
        v = s12[t] * a1 * a2[t] - b1 * b2[t]
        o[t] = v if need2[t] else unscored


@njit(cache=True)
def _ncc_block(i1, i2t, a1, b1, a2t, b2t, need1, need2t, klo, khi, kmin, kmax, c0, c1, half,
               fill, quant, out):  # pragma: no cover - compiled
    """out[cb, i, kk] = S12 a1[i, c] a2[j, c] - b1[i, c] b2[j, c] with a = 1 / (n sigma) and
    b = mu / sigma (so that the value is the NCC), for needed cells inside the band; image 2
    and its factors transposed ((N, M): ``i2t[c, j]``). ``out`` is float32, or int16 fixed
    point with ``quant``; ``fill`` (of out's type) marks the cells not scored."""
    m, n = i1.shape
    nk = kmax - kmin + 1
    nb = c1 - c0
    ca = max(c0 - half, 0)  # halo columns inside the image
    cz = min(c1 + half, n)
    cs = np.zeros((cz - ca, nk))  # window sums over rows, per column and shift
    hs = np.empty(nk)  # window sums over rows and columns (S12) along the row
    for i in range(min(half, m)):  # rows whose window leaves the image
        for cb in range(nb):
            out[cb, i, :] = fill
            out[cb, m - 1 - i, :] = fill
    # window rows i - half .. i + half: row ra = i + half enters, rb = i - half - 1 leaves
    for i in range(-half, m - half):
        ra = i + half
        rb = i - half - 1
        scored = i >= half
        if scored:
            scored = False
            for c in range(c0, c1):
                if need1[i, c]:
                    scored = True
                    break
            if not scored:
                for cb in range(nb):
                    out[cb, i, :] = fill
        if not scored:
            for c in range(ca, cz):
                bv = i1[rb, c] if rb >= 0 else 0.0
                _column_step(cs[c - ca], i2t[c], i1[ra, c], bv, ra, rb, kmin, m)
            continue
        # shifts whose row j = i + k of image 2 has its window inside the image
        ja = max(0, half - i - kmin)
        jb = min(nk - 1, m - half - 1 - i - kmin)
        cw = min(c0 + half + 1, cz)  # the columns of the first window
        for c in range(ca, cw):
            bv = i1[rb, c] if rb >= 0 else 0.0
            _column_step(cs[c - ca], i2t[c], i1[ra, c], bv, ra, rb, kmin, m)
        h = hs[ja:jb + 1]
        h[:] = 0.0
        for c in range(max(c0 - half, ca), cw):
            _add(h, cs[c - ca, ja:jb + 1])
        base = i + kmin  # row of image 2 of the shift kmin
        for cb in range(nb):
            c = c0 + cb
            if cb > 0:  # column c + half enters the window, c - half - 1 leaves
                cadd = c + half
                crem = c - half - 1
                if cadd < cz:
                    bv = i1[rb, cadd] if rb >= 0 else 0.0
                    _column_step(cs[cadd - ca], i2t[cadd], i1[ra, cadd], bv, ra, rb, kmin, m)
                    if crem >= ca:
                        _add_sub(h, cs[cadd - ca, ja:jb + 1], cs[crem - ca, ja:jb + 1])
                    else:
                        _add(h, cs[cadd - ca, ja:jb + 1])
                elif crem >= ca:
                    _sub(h, cs[crem - ca, ja:jb + 1])
            o = out[cb, i]
            lo = max(ja, klo[i, c] - kmin)
            hi = min(jb, khi[i, c] - kmin)
            if not need1[i, c] or hi < lo:
                o[:] = fill
                continue
            o[:lo] = fill
            o[hi + 1:] = fill
            if quant:
                _scores_int16(o[lo:hi + 1], hs[lo:hi + 1], a1[i, c], b1[i, c],
                              a2t[c, base + lo:base + hi + 1], b2t[c, base + lo:base + hi + 1],
                              need2t[c, base + lo:base + hi + 1], fill)
            else:
                _scores_float(o[lo:hi + 1], hs[lo:hi + 1], a1[i, c], b1[i, c],
                              a2t[c, base + lo:base + hi + 1], b2t[c, base + lo:base + hi + 1],
                              need2t[c, base + lo:base + hi + 1], fill)


class NccInputs:
    """Both matching images prepared once for :func:`ncc_block` (see :func:`prepare_ncc`).

    ``a`` (M, N) and ``bt`` (N, M, transposed) are the centred images [float64];
    ``a1, b1`` (M, N) and ``a2t, b2t`` (N, M) the per-pixel factors ``1 / (n sigma)``,
    ``(mu - ref) / sigma`` and ``1 / sigma``, ``(mu - ref) / sigma``; ``need1`` (M, N) and
    ``need2t`` (N, M) the pixels scored.
    """

    def __init__(self, a, bt, a1, b1, a2t, b2t, need1, need2t, window):
        self.a, self.bt = a, bt
        self.a1, self.b1, self.a2t, self.b2t = a1, b1, a2t, b2t
        self.need1, self.need2t = need1, need2t
        self.window = window

    @property
    def shape(self) -> tuple[int, int]:
        return self.a.shape


def prepare_ncc(img1: np.ndarray, img2: np.ndarray, valid1: np.ndarray, valid2: np.ndarray, *,
                window: int = DEFAULT_WINDOW, min_std: float = 1e-3,
                need1: np.ndarray | None = None, need2: np.ndarray | None = None) -> NccInputs:
    """Window statistics of both images and the cells to score.

    ``need1`` / ``need2`` (bool (M, N), optional) restrict the scored pixels of each image
    (e.g. cloud pixels: the dynamic programming gives other cells a neutral score anyway);
    pixels whose window is invalid (:func:`window_stats`) are never scored.
    """
    mu1, is1, ok1 = window_stats(img1, valid1, window=window, min_std=min_std)
    mu2, is2, ok2 = window_stats(img2, valid2, window=window, min_std=min_std)
    # centring on a common mean keeps the running sums well conditioned
    ref = 0.5 * (float(np.mean(mu1[ok1])) if ok1.any() else 0.0) + \
        0.5 * (float(np.mean(mu2[ok2])) if ok2.any() else 0.0)
    a = np.ascontiguousarray(np.where(valid1 & np.isfinite(img1), img1 - ref, 0.0), np.float64)
    b = np.where(valid2 & np.isfinite(img2), img2 - ref, 0.0).astype(np.float64, copy=False)
    n = float(window * window)
    n1 = ok1 if need1 is None else ok1 & need1
    n2 = ok2 if need2 is None else ok2 & need2
    tr = np.ascontiguousarray  # image 2 and its factors transposed: (N, M)
    return NccInputs(a, tr(b.T), is1 / n, (mu1 - ref) * is1, tr(is2.T),
                     tr(((mu2 - ref) * is2).T), np.ascontiguousarray(n1), tr(n2.T), window)


def ncc_block(prep: NccInputs, k_lo: np.ndarray, k_hi: np.ndarray, c0: int, c1: int, *,
              k_range: tuple[int, int] | None = None, buffer: np.ndarray | None = None,
              unscored: float = np.nan, quantize: bool = False) -> tuple[np.ndarray, int]:
    """NCC scores of columns ``c0 .. c1 - 1`` for every shift of the band.

    Parameters
    ----------
    prep : NccInputs from :func:`prepare_ncc`.
    k_lo, k_hi : ndarray (M, N) int
        Per-pixel band of shifts ``k = j - i`` (inclusive).
    c0, c1 : int
        Column block.
    k_range : (kmin, kmax), optional
        Shifts to score (default: the band's extent within the block).
    buffer : ndarray float32 or int16 (the volume's type), optional
        Memory to hold the volume (reused across blocks; at least as many elements).
    unscored : float
        Value of cells not scored: outside the band, an invalid window, a pixel not needed.
    quantize : bool
        Store int16 fixed point (NCC x :data:`QUANT_SCALE`, resolution 3e-5) instead of
        float32: half the memory, so column blocks twice as wide for the same budget;
        ``unscored`` must then be finite (0: the neutral score of the dynamic programming).

    Returns
    -------
    volume : ndarray (c1 - c0, M, K) float32 or int16, ``volume[c - c0, i, k - kmin]``
    kmin : int
    """
    m, n = prep.shape
    half = prep.window // 2
    if quantize and not np.isfinite(unscored):
        raise ValueError("quantize=True needs a finite 'unscored' value")
    band = k_lo[:, c0:c1] <= k_hi[:, c0:c1]
    if k_range is None:
        if not band.any():
            return np.full((c1 - c0, m, 1), unscored, np.float32), 0
        kmin = int(k_lo[:, c0:c1][band].min())
        kmax = int(k_hi[:, c0:c1][band].max())
    else:
        kmin, kmax = (int(v) for v in k_range)
    shape = (c1 - c0, m, kmax - kmin + 1)
    size = shape[0] * shape[1] * shape[2]
    dtype = np.int16 if quantize else np.float32
    if quantize:  # the fixed point of the score 'unscored'
        fill = np.int16(np.floor(min(max(unscored, -1.0), 1.0) * QUANT_SCALE + 0.5))
    else:
        fill = np.float32(unscored)
    if buffer is not None and buffer.size >= size and buffer.dtype == dtype:
        out = buffer.ravel()[:size].reshape(shape)
    else:
        out = np.empty(shape, dtype=dtype)
    _ncc_block(prep.a, prep.bt, prep.a1, prep.b1, prep.a2t, prep.b2t, prep.need1, prep.need2t,
               k_lo.astype(np.int64), k_hi.astype(np.int64), kmin, kmax, int(c0), int(c1),
               half, fill, bool(quantize), out)
    return out, kmin


def ncc_volume(img1: np.ndarray, img2: np.ndarray, valid1: np.ndarray, valid2: np.ndarray,
               k_lo: np.ndarray, k_hi: np.ndarray, *, window: int = DEFAULT_WINDOW,
               min_std: float = 1e-3) -> tuple[np.ndarray, int]:
    """The whole score volume (N, M, K) for small images (NaN where not scored, see
    :func:`ncc_block`)."""
    prep = prepare_ncc(img1, img2, valid1, valid2, window=window, min_std=min_std)
    return ncc_block(prep, k_lo, k_hi, 0, img1.shape[1])
