"""Normalised cross-correlation score volume along rectified columns (seed section 5.3.6).

For rectified pseudo-images whose epipolar lines are the same columns, the matching score of
row ``i`` of image 1 and row ``j = i + k`` of image 2 in column ``c`` is the normalised cross
correlation (Lewis 1995) of the 41 x 41 windows centred there:

    D(i, c, k) = (S12 / n - mu1 mu2) / (sigma1 sigma2)

with window means and standard deviations from box filters (:func:`window_stats`, OpenCV
``boxFilter``) and the window sums of products ``S12`` from running sums (an integral image
along rows, then along columns) for each shift ``k``: the cost is O(M N K), independent of the
window size, with no loop over pixels in Python (the running sums are compiled with numba).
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


@njit(cache=True)
def _ncc_block(i1, i2, a1, b1, a2, b2, need1, need2, klo, khi, kmin, kmax, c0, c1, half,
               unscored, quant, out):  # pragma: no cover - compiled
    """out[cb, i, kk] = S12 a1[i, c] a2[j, c] - b1[i, c] b2[j, c] with a = 1 / (n sigma) and
    b = mu / sigma (so that the value is the NCC), for needed cells inside the band."""
    m, n = i1.shape
    nk = kmax - kmin + 1
    nb = c1 - c0
    nh = nb + 2 * half
    win = 2 * half + 1
    colsum = np.zeros((nk, nh))
    hs = np.empty(nb)
    tmp = np.empty((nk, nb), np.float32)
    ca = max(c0 - half, 0)  # halo columns inside the image
    cz = min(c1 + half, n)
    off = half - c0
    for i in range(m):
        any1 = False
        for cb in range(nb):
            if need1[i, c0 + cb]:
                any1 = True
                break
        for kk in range(nk):
            k = kmin + kk
            r0 = max(0, -k)
            r1 = min(m, m - k)
            if i < r0 + half or i >= r1 - half:
                for cb in range(nb):
                    tmp[kk, cb] = unscored
                continue
            cs = colsum[kk]
            if i == r0 + half:  # first full window of this shift: rows r0 .. r0 + win - 1
                cs[:] = 0.0
                for r in range(r0, r0 + win):
                    for c in range(ca, cz):
                        cs[c + off] += i1[r, c] * i2[r + k, c]
            else:  # running sums: add row i + half, drop row i - half - 1
                ra = i + half
                rb = i - half - 1
                for c in range(ca, cz):
                    cs[c + off] += i1[ra, c] * i2[ra + k, c] - i1[rb, c] * i2[rb + k, c]
            if not any1:
                for cb in range(nb):
                    tmp[kk, cb] = unscored
                continue
            j = i + k
            s = 0.0
            for ch in range(win):
                s += cs[ch]
            hs[0] = s
            for cb in range(1, nb):
                s += cs[cb + 2 * half] - cs[cb - 1]
                hs[cb] = s
            for cb in range(nb):
                c = c0 + cb
                if need1[i, c] and need2[j, c] and klo[i, c] <= k <= khi[i, c]:
                    tmp[kk, cb] = hs[cb] * a1[i, c] * a2[j, c] - b1[i, c] * b2[j, c]
                else:
                    tmp[kk, cb] = unscored
        if quant:  # int16 fixed point (finite values: see ncc_block)
            for cb in range(nb):
                for kk in range(nk):
                    v = min(max(tmp[kk, cb], -1.0), 1.0) * 32767.0
                    out[cb, i, kk] = int(v + 32768.5) - 32768
        else:
            for cb in range(nb):
                for kk in range(nk):
                    out[cb, i, kk] = tmp[kk, cb]


class NccInputs:
    """Both matching images prepared once for :func:`ncc_block` (see :func:`prepare_ncc`)."""

    def __init__(self, a, b, a1, b1, a2, b2, need1, need2, window):
        self.a, self.b = a, b
        self.a1, self.b1, self.a2, self.b2 = a1, b1, a2, b2
        self.need1, self.need2 = need1, need2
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
    a = np.ascontiguousarray(np.where(valid1 & np.isfinite(img1), img1 - ref, 0.0), np.float32)
    b = np.ascontiguousarray(np.where(valid2 & np.isfinite(img2), img2 - ref, 0.0), np.float32)
    n = float(window * window)
    n1 = ok1 if need1 is None else ok1 & need1
    n2 = ok2 if need2 is None else ok2 & need2
    return NccInputs(a, b, is1 / n, (mu1 - ref) * is1, is2, (mu2 - ref) * is2,
                     np.ascontiguousarray(n1), np.ascontiguousarray(n2), window)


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
    buffer : ndarray float32, optional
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
    if buffer is not None and buffer.size >= size and buffer.dtype == dtype:
        out = buffer.ravel()[:size].reshape(shape)
    else:
        out = np.empty(shape, dtype=dtype)
    _ncc_block(prep.a, prep.b, prep.a1, prep.b1, prep.a2, prep.b2, prep.need1, prep.need2,
               k_lo.astype(np.int64), k_hi.astype(np.int64), kmin, kmax, int(c0), int(c1),
               half, float(unscored), bool(quantize), out)
    return out, kmin


def ncc_volume(img1: np.ndarray, img2: np.ndarray, valid1: np.ndarray, valid2: np.ndarray,
               k_lo: np.ndarray, k_hi: np.ndarray, *, window: int = DEFAULT_WINDOW,
               min_std: float = 1e-3) -> tuple[np.ndarray, int]:
    """The whole score volume (N, M, K) for small images (NaN where not scored, see
    :func:`ncc_block`)."""
    prep = prepare_ncc(img1, img2, valid1, valid2, window=window, min_std=min_std)
    return ncc_block(prep, k_lo, k_hi, 0, img1.shape[1])
