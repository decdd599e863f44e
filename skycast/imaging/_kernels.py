"""numba kernels for the per-pixel hot loops (one fused, multi-threaded pass each).

Each kernel has a numpy/OpenCV reference implementation in its public module; the tests check
they agree. ``HAVE_NUMBA`` is False where numba is missing and the references are used.
"""

from __future__ import annotations

import numpy as np

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False


if HAVE_NUMBA:

    @numba.njit(parallel=True, cache=True, nogil=True)
    def bilinear_demosaic(x, tile, out):  # pragma: no cover - compiled
        """Bilinear demosaic of ``x`` (H, W) float32 with colour ``tile`` (2, 2) into ``out``
        (H, W, 3); mirror (reflect-101) borders, identical to the filter-kernel version."""
        h, w = x.shape
        for i in numba.prange(h):
            im = i - 1 if i > 0 else 1
            ip = i + 1 if i < h - 1 else h - 2
            for j in range(w):
                jm = j - 1 if j > 0 else 1
                jp = j + 1 if j < w - 1 else w - 2
                c = tile[i & 1, j & 1]
                v = x[i, j]
                if c == 1:
                    ch = tile[i & 1, (j + 1) & 1]  # colour of the horizontal neighbours
                    cv = tile[(i + 1) & 1, j & 1]  # colour of the vertical neighbours
                    out[i, j, 1] = v
                    out[i, j, ch] = np.float32(0.5) * (x[i, jm] + x[i, jp])
                    out[i, j, cv] = np.float32(0.5) * (x[im, j] + x[ip, j])
                else:
                    out[i, j, c] = v
                    out[i, j, 1] = np.float32(0.25) * (x[i, jm] + x[i, jp] + x[im, j] + x[ip, j])
                    out[i, j, 2 - c] = np.float32(0.25) * (
                        x[im, jm] + x[im, jp] + x[ip, jm] + x[ip, jp]
                    )

    @numba.njit(parallel=True, cache=True, nogil=True)
    def encode_uint16(x2d, inv_scale, max_code, fill, out):  # pragma: no cover - compiled
        n = x2d.shape[0]
        for i in numba.prange(n):
            for j in range(x2d.shape[1]):
                v = x2d[i, j]
                if v != v:
                    out[i, j] = fill
                else:
                    q = v * inv_scale
                    if q < 0:
                        q = 0.0
                    elif q > max_code:
                        q = max_code
                    out[i, j] = np.uint16(np.rint(q))
