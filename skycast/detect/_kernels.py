"""numba kernels of the clear-sky library, its build and its classifier (one fused pass per step).

Each has a numpy reference in :mod:`skycast.detect.csl` (``use_numba=False``) or
:mod:`skycast.detect.csl_library` (``ClearSkyLibrary.add_image(use_numba=False)``); the tests
check that both agree. ``HAVE_NUMBA`` is False where numba is missing and the references are used.
"""

from __future__ import annotations

import numpy as np

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

if HAVE_NUMBA:

    @numba.njit(cache=True, nogil=True)
    def csl_pass1(img, index, eps, zbin, vec, sun, cos_edges, lut, table, rbr_out, csl_out,
                  cos_out):  # pragma: no cover - compiled
        """Per sky pixel k (image row ``index[k]`` of ``img`` (n_pixels, bands)): RBR, the
        cosine of the scattering angle and the library RBR (its scattering bin found among
        the bins' edge cosines ``cos_edges`` from the guess ``lut``, no arccos)."""
        n = zbin.shape[0]
        nc = table.shape[1]
        m = lut.shape[0] - 1
        for k in range(n):
            p = index[k]
            rbr_out[k] = (np.float32(img[p, 0]) + eps) / (np.float32(img[p, 2]) + eps)
            d = vec[k, 0] * sun[0] + vec[k, 1] * sun[1] + vec[k, 2] * sun[2]
            if d > 1.0:
                d = np.float32(1.0)
            elif d < -1.0:
                d = np.float32(-1.0)
            cos_out[k] = d
            c = lut[int((d + 1.0) * 0.5 * m)]
            while c + 1 < nc and d <= cos_edges[c + 1]:
                c += 1
            while c > 0 and d > cos_edges[c]:
                c -= 1
            csl_out[k] = table[zbin[k], c]

    @numba.njit(cache=True, nogil=True)
    def csl_pass2(rbr, csl, cos_chi, hcf, thin, thick, cos_sun, index, out):  # pragma: no cover
        """Classes 0/1/2 into ``out[index[k]]`` (255 nearer the sun than the angle whose cosine
        is ``cos_sun``, or where RBR is not finite)."""
        n = rbr.shape[0]
        for k in range(n):
            r = rbr[k]
            p = index[k]
            if not (r == r) or cos_chi[k] > cos_sun:
                out[p] = 255
            elif r - csl[k] > thick:
                out[p] = 2
            elif r - hcf * csl[k] > thin:
                out[p] = 1
            else:
                out[p] = 0

    @numba.njit(cache=True, nogil=True)
    def obstruction_sums(img, fov, valid, eps, n, s1, s2, bright):  # pragma: no cover
        """One image into the obstruction sums (:meth:`skycast.detect.obstruction.
        ObstructionAccumulator.add`), per pixel p of ``img`` (n_pixels, bands) float32: usable
        where ``fov`` and ``valid`` hold and every band is finite; there ``n`` += 1, ``s1`` +=
        R / B and ``s2`` += (R / B)^2 (float64 of the float32 ratio ``(R + eps) / (B + eps)``);
        ``bright`` (every pixel) the float32 band mean, summed band by band. Returns ``ok``
        (bool, the usable pixels) and their number."""
        npx, nb = img.shape
        used = 0
        ok = np.zeros(npx, np.bool_)
        for p in range(npx):
            b = img[p, 0]
            fin = b == b and abs(b) != np.inf
            for j in range(1, nb):
                x = img[p, j]
                b += x
                if not (x == x and abs(x) != np.inf):
                    fin = False
            bright[p] = b / np.float32(nb)
            if fov[p] and valid[p] and fin:
                ok[p] = True
                used += 1
        if used == 0:
            return ok, used
        for p in range(npx):
            if ok[p]:
                q = (img[p, 0] + eps) / (img[p, 2] + eps)
                n[p] += 1
                q64 = np.float64(q)
                s1[p] += q64
                s2[p] += q64 * q64
        return ok, used

    @numba.njit(cache=True, nogil=True)
    def csl_accumulate(r, zen, chi, sky, min_chi, zstep, cstep, far_chi, count, rsum, rsumsq,
                       zb_far, cb_far, v_far):  # pragma: no cover - compiled
        """One clear image into per-bin sums (:meth:`skycast.detect.csl_library.
        ClearSkyLibrary.add_image`), pixel by pixel in order as ``np.bincount`` adds them:
        usable where the RBR ``r``, the zenith and the scattering angle are finite, the zenith
        below 90 deg, the angle at least ``min_chi`` and ``sky`` holds; bin (zenith / zstep,
        chi / cstep) truncated and clipped to ``count``'s (n_zenith, n_scattering); ``count``
        += 1, ``rsum`` += float64(r), ``rsumsq`` += its square. The usable pixels farther than
        ``far_chi`` from the sun leave their bins and RBR in ``zb_far``, ``cb_far``,
        ``v_far``. Returns (usable pixels, far pixels)."""
        nz, nc = count.shape
        n_ok = 0
        n_far = 0
        for p in range(r.shape[0]):
            x = r[p]
            z = zen[p]
            c = chi[p]
            if not (sky[p] and x == x and abs(x) != np.inf and z == z and abs(z) != np.inf
                    and c == c and abs(c) != np.inf and z < 90 and c >= min_chi):
                continue
            n_ok += 1
            zb = int(z / zstep)
            zb = 0 if zb < 0 else (nz - 1 if zb > nz - 1 else zb)
            cb = int(c / cstep)
            cb = 0 if cb < 0 else (nc - 1 if cb > nc - 1 else cb)
            v = np.float64(x)
            count[zb, cb] += 1
            rsum[zb, cb] += v
            rsumsq[zb, cb] += v * v
            if c > far_chi:
                zb_far[n_far] = zb
                cb_far[n_far] = cb
                v_far[n_far] = v
                n_far += 1
        return n_ok, n_far
