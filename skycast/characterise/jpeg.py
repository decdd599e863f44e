"""The linearity fit on a nonlinear camera: 8-bit JPEG brackets against Debevec and Malik.

The exposure-pair equations of :mod:`.linearity` do not assume a linear camera: with the JPEG
codes as signals they recover the log inverse response ``g(z) = ln z - h(z)`` up to a
constant, the curve the ingest recovers from the same bracket with Debevec and Malik's method
(:func:`skycast.imaging.response.recover_response`). :func:`compare_jpeg_response` runs both on
one bracket and reports how far they agree: the RMS difference of the two ``g`` over the codes
both constrain (the constant removed), the exposure ratios each implies for the bracket's pairs
(median over pixels of ``exp(g(z_j) - g(z_i))``, against the recorded times), and the seed's
fig. 2.8 ratio (measured over modelled longer exposure) computed through the Debevec-Malik
response, which is 1 where the ingest's linearisation holds.

References
----------
Debevec, P. E. and Malik, J. (1997), Recovering high dynamic range radiance maps from
photographs, SIGGRAPH 97, doi:10.1145/258734.258884.
Urquhart (2014), section 2.5.4, fig. 2.8.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.characterise.linearity import exposure_pairs, fit_response, ratio_curve
from skycast.errors import BadInputError
from skycast.imaging._checks import check_exposure_times, check_ldr_bracket
from skycast.imaging.response import recover_response

__all__ = ["compare_jpeg_response"]


def compare_jpeg_response(images, exposure_times_s: Sequence[float], *, mask=None,
                          n_samples: int = 40_000, code_range: tuple[int, int] = (12, 240),
                          seed: int = 0) -> dict:
    """Linearity-fit response against the Debevec-Malik response of one 8-bit bracket.

    Parameters
    ----------
    images : (n, H, W, 3) uint8 RGB bracket, shortest exposure first
    exposure_times_s : n increasing exposure times [s]
    mask : (H, W) bool pixels to use (e.g. the fisheye's image circle)
    n_samples : pixels sampled for the linearity fit
    code_range : codes over which the curves are compared
    seed : pixel sampling seed

    Returns
    -------
    dict: ``response_rms_ln`` (per channel), ``response_max_ln``, ``exposure_ratio_linearity``
    and ``exposure_ratio_debevec_malik`` (per pair, per channel), ``exposure_ratio_recorded``,
    ``ratio_curve_max_deviation`` (per channel, fig. 2.8 through the Debevec-Malik response),
    and the curves ``codes``, ``g_linearity`` and ``g_debevec_malik`` (constants aligned).
    """
    imgs = check_ldr_bracket(images)
    t = check_exposure_times(exposure_times_s, imgs.shape[0])
    if imgs.shape[0] < 2:
        raise BadInputError("bracket", "needs at least two exposures")
    n, h, w, _ = imgs.shape
    ok = np.ones((h, w), bool) if mask is None else np.asarray(mask, bool)
    cand = np.flatnonzero(ok.ravel())
    if cand.size == 0:
        raise BadInputError("bracket", "the mask leaves no pixels")
    rng = np.random.default_rng(seed)
    pick = cand if cand.size <= n_samples else rng.choice(cand, n_samples, replace=False)
    flat = imgs.reshape(n, -1, 3)
    x = np.concatenate([flat[:, pick, c].astype(np.float64) for c in range(3)], axis=1)
    ch = np.repeat(np.arange(3), pick.size)
    fit = fit_response(t, x, channels=ch, channel_names=["R", "G", "B"], ceiling_counts=250.0,
                       min_counts=3.0, gauge_counts=(64.0, 160.0), tolerance=0.01)
    g_dm = recover_response(imgs, t, mask=mask, seed=seed)
    z = np.arange(code_range[0], code_range[1] + 1, dtype=np.float64)
    out: dict = {"codes": z.tolist(), "g_linearity": [], "g_debevec_malik": [],
                 "response_rms_ln": [], "response_max_ln": []}
    g_lin_full = np.full((256, 3), np.nan)
    for c in range(3):
        gl = fit.log_inverse_response(z, c)
        gd = g_dm[z.astype(int), c]
        d = gl - gd
        off = float(np.mean(d))
        out["g_linearity"].append((gl - off).tolist())
        out["g_debevec_malik"].append(gd.tolist())
        out["response_rms_ln"].append(float(np.sqrt(np.mean((d - off) ** 2))))
        out["response_max_ln"].append(float(np.max(np.abs(d - off))))
        zz = np.arange(1, 256, dtype=np.float64)
        g_lin_full[1:, c] = fit.log_inverse_response(zz, c)
    pairs = exposure_pairs(t, max_ratio=1e9)
    rec, r_lin, r_dm = [], [], []
    lo, hi = code_range
    for i, j in pairs:
        rec.append(float(t[j] / t[i]))
        rl, rd = [], []
        for c in range(3):
            zi, zj = flat[i, pick, c].astype(int), flat[j, pick, c].astype(int)
            sel = (zi >= lo) & (zi <= hi) & (zj >= lo) & (zj <= hi)
            if sel.sum() < 50:
                rl.append(float("nan"))
                rd.append(float("nan"))
                continue
            rl.append(float(np.exp(np.median(g_lin_full[zj[sel], c] - g_lin_full[zi[sel], c]))))
            rd.append(float(np.exp(np.median(g_dm[zj[sel], c] - g_dm[zi[sel], c]))))
        r_lin.append(rl)
        r_dm.append(rd)
    out["exposure_pairs_s"] = [(float(t[i]), float(t[j])) for i, j in pairs]
    out["exposure_ratio_recorded"] = rec
    out["exposure_ratio_linearity"] = r_lin
    out["exposure_ratio_debevec_malik"] = r_dm

    def lin_dm(v, c):
        return np.exp(np.interp(v, np.arange(256), g_dm[:, c]))

    rc = ratio_curve(t, x, ratio=float(t[1] / t[0]), channels=ch, ceiling_counts=float(hi),
                     bins=np.linspace(lo, hi, 24), linearize=lin_dm, min_count=50)
    dev = np.abs(rc["median"] - 1.0)
    out["ratio_curve_max_deviation"] = [float(np.nanmax(dev[c])) if np.isfinite(dev[c]).any()
                                        else float("nan") for c in range(3)]
    out["ratio_curve"] = {"bin_centres": rc["bin_centres_counts"].tolist(),
                          "median": rc["median"].tolist()}
    out["linearity_rms_residual"] = fit.rms_residual
    return out
