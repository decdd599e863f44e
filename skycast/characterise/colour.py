"""Colour-correction matrix from a reference chart (seed section 2.5.8).

The USI applies Truesense Imaging's D75 matrix; the seed plans to "use a color reference chart
(e.g. the IT8.7/2-1993 calibration target) in order to improve the color balance". Here the
matrix is fitted to the linear RGB of a chart's patches, measured in an HDR (or single linear)
image after dark and flat correction and demosaicing, against the patches' reference linear
RGB. With ``preserve_white`` the fit is constrained so the chart's white patch maps exactly to
its reference (a white-balanced camera keeps neutral grey neutral; rows of such a matrix sum to
one, as the D75 matrix's nearly do).

:data:`COLORCHECKER_SRGB` are the 24 patches of the X-Rite ColorChecker Classic as the commonly
published 8-bit sRGB values (D65); :func:`reference_linear_rgb` linearises them with the sRGB
transfer function (IEC 61966-2-1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_rgb

__all__ = ["COLORCHECKER_SRGB", "COLORCHECKER_NAMES", "reference_linear_rgb", "srgb_to_linear",
           "patch_means", "ColourResult", "fit_colour_matrix"]

COLORCHECKER_NAMES = (
    "dark skin", "light skin", "blue sky", "foliage", "blue flower", "bluish green",
    "orange", "purplish blue", "moderate red", "purple", "yellow green", "orange yellow",
    "blue", "green", "red", "yellow", "magenta", "cyan",
    "white", "neutral 8", "neutral 6.5", "neutral 5", "neutral 3.5", "black",
)
COLORCHECKER_SRGB = np.array([
    [115, 82, 68], [194, 150, 130], [98, 122, 157], [87, 108, 67], [133, 128, 177],
    [103, 189, 170], [214, 126, 44], [80, 91, 166], [193, 90, 99], [94, 60, 108],
    [157, 188, 64], [224, 163, 46], [56, 61, 150], [70, 148, 73], [175, 54, 60],
    [231, 199, 31], [187, 86, 149], [8, 133, 161], [243, 243, 242], [200, 200, 200],
    [160, 160, 160], [122, 122, 121], [85, 85, 85], [52, 52, 52],
], dtype=np.float64)
"""ColorChecker Classic patches, 8-bit sRGB (row by row, white is index 18)."""
WHITE_INDEX = 18


def srgb_to_linear(v) -> np.ndarray:
    """sRGB-encoded values in 0..1 to linear (IEC 61966-2-1)."""
    v = np.asarray(v, np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def reference_linear_rgb() -> np.ndarray:
    """(24, 3) linear RGB of the ColorChecker patches (white about 0.9)."""
    return srgb_to_linear(COLORCHECKER_SRGB / 255.0)


def patch_means(rgb, boxes, *, trim: float = 0.2) -> np.ndarray:
    """Mean linear RGB inside each patch box, (N, 3).

    Parameters
    ----------
    rgb : (H, W, 3) linear image
    boxes : (N, 4) int ``row0, row1, col0, col1`` (half-open) of each patch [px]
    trim : fraction of each side left out (edges, blur)
    """
    img = check_rgb(rgb, source="colour chart")
    b = np.asarray(boxes, np.int64)
    if b.ndim != 2 or b.shape[1] != 4:
        raise BadInputError("colour chart", f"patch boxes must be (N, 4), got {b.shape}")
    out = np.empty((len(b), 3))
    h, w = img.shape[:2]
    for i, (r0, r1, c0, c1) in enumerate(b):
        if not (0 <= r0 < r1 <= h and 0 <= c0 < c1 <= w):
            raise BadInputError("colour chart", f"patch {i} box {tuple(int(v) for v in (r0, r1, c0, c1))} "
                                f"lies outside the {w}x{h} image")
        dr, dc = int((r1 - r0) * trim), int((c1 - c0) * trim)
        sub = img[r0 + dr: r1 - dr, c0 + dc: c1 - dc].reshape(-1, 3)
        out[i] = np.nanmean(sub.astype(np.float64), axis=0)
    return out


@dataclass
class ColourResult:
    """Result of :func:`fit_colour_matrix`.

    Attributes
    ----------
    ccm : (3, 3) matrix, rows = output R, G, B (``rgb_out = ccm @ rgb_in``)
    measured, reference, corrected : (N, 3) patch RGB (measured normalised by its white)
    rms_before, rms_after : RMS patch error of normalised measured and corrected [1]
    rbr_rms_before, rbr_rms_after : RMS error of ln(red-blue ratio) over the patches [1]
    """

    ccm: np.ndarray
    measured: np.ndarray
    reference: np.ndarray
    corrected: np.ndarray
    rms_before: float
    rms_after: float
    rbr_rms_before: float
    rbr_rms_after: float

    def summary(self) -> dict:
        return {"color_correction_matrix": self.ccm.tolist(),
                "colour_rms_before": self.rms_before, "colour_rms_after": self.rms_after,
                "colour_rbr_rms_before": self.rbr_rms_before,
                "colour_rbr_rms_after": self.rbr_rms_after, "colour_patches": len(self.measured)}


def fit_colour_matrix(measured, reference, *, white_index: int | None = WHITE_INDEX,
                      preserve_white: bool = True) -> ColourResult:
    """Least-squares CCM mapping measured patch RGB to reference linear RGB (section 2.5.8).

    Parameters
    ----------
    measured : (N, 3) linear camera RGB of the patches (any scale)
    reference : (N, 3) reference linear RGB
    white_index : the white patch (scales the measured values; None: match mean luminance)
    preserve_white : constrain ``ccm @ measured_white = reference_white`` exactly

    Returns
    -------
    ColourResult

    References
    ----------
    Urquhart (2014), section 2.5.8. Finlayson, G. D., Mackiewicz, M. and Hurlbert, A. (2015),
    Color correction using root-polynomial regression, IEEE TIP 24(5), 1460-1470,
    doi:10.1109/TIP.2015.2405336 (the linear 3x3 case).
    """
    a = np.asarray(measured, np.float64)
    b = np.asarray(reference, np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape or a.shape[0] < 4:
        raise BadInputError("colour chart", f"need two (N >= 4, 3) patch arrays, got {a.shape} "
                            f"and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise BadInputError("colour chart", "patch values must be finite")
    if white_index is not None:
        s = b[white_index, 1] / a[white_index, 1]
    else:
        s = b.mean() / a.mean()
    an = a * s
    ata = an.T @ an
    m = np.linalg.solve(ata, an.T @ b).T  # rows: outputs
    if preserve_white and white_index is not None:
        wm, wr = an[white_index], b[white_index]
        ainv = np.linalg.inv(ata)
        q = ainv @ wm
        for i in range(3):
            m[i] -= q * (m[i] @ wm - wr[i]) / (wm @ q)
    corr = an @ m.T

    def rbr_rms(x):  # in ln(RBR): blue-less patches would dominate a plain difference
        with np.errstate(invalid="ignore", divide="ignore"):
            d = np.log(x[:, 0] / x[:, 2]) - np.log(b[:, 0] / b[:, 2])
        d = d[np.isfinite(d)]
        return float(np.sqrt(np.mean(d * d))) if d.size else float("nan")

    return ColourResult(m, an, b, corr, float(np.sqrt(np.mean((an - b) ** 2))),
                        float(np.sqrt(np.mean((corr - b) ** 2))), rbr_rms(an), rbr_rms(corr))
