"""Colour correction of demosaiced linear images (seed section 2.5.8).

The USI applies a 3x3 colour-correction matrix (CCM) to linear RGB: ``rgb_out = M @ rgb_in`` per
pixel, rows of ``M`` giving the output channels. :data:`USI_D75_CCM` is the matrix of the seed
(Truesense Imaging's D75 matrix for the KAI-04022 sensor behind the Wratten ND filter).
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_rgb

__all__ = ["USI_D75_CCM", "apply_ccm", "fit_ccm"]

USI_D75_CCM = np.array(
    [
        [1.51018, -0.24732, -0.26286],
        [-0.06149, 1.18892, -0.12742],
        [0.08708, -0.53623, 1.44915],
    ],
    dtype=np.float64,
)
"""Colour-correction matrix D75 of the seed, sec. 2.5.8 (rows = output R, G, B)."""


def _check_ccm(ccm) -> np.ndarray:
    m = np.asarray(ccm, dtype=np.float64)
    if m.shape != (3, 3):
        raise BadInputError("ccm", f"colour-correction matrix must be 3x3, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise BadInputError("ccm", "colour-correction matrix holds non-finite values")
    return m


def apply_ccm(rgb, ccm) -> np.ndarray:
    """Apply a colour-correction matrix to a linear RGB image (seed sec. 2.5.8).

    Parameters
    ----------
    rgb : (H, W, 3) linear RGB [any linear unit, e.g. counts]
    ccm : (3, 3) matrix, ``out[..., i] = sum_j ccm[i, j] * rgb[..., j]``

    Returns
    -------
    (H, W, 3) float32, same unit as ``rgb``. Values may become negative for saturated or
    strongly coloured pixels; they are not clipped (clipping belongs to display).
    """
    x = check_rgb(rgb, source="apply_ccm")
    m = _check_ccm(ccm).astype(np.float32)
    x = x.astype(np.float32, copy=False)
    h, w, _ = x.shape
    return (x.reshape(-1, 3) @ m.T).reshape(h, w, 3)


def fit_ccm(measured, reference) -> np.ndarray:
    """Least-squares CCM mapping measured linear RGB patches to reference values.

    For a colour reference chart (the seed's suggested IT8.7/2 target): solves
    ``reference ~= measured @ M.T`` for the 3x3 ``M``.

    Parameters
    ----------
    measured, reference : (N, 3) linear RGB of N >= 3 patches

    Returns
    -------
    (3, 3) float64 matrix for :func:`apply_ccm`.
    """
    a = np.asarray(measured, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape or a.shape[0] < 3:
        raise BadInputError("fit_ccm", f"need two (N>=3, 3) arrays, got {a.shape} and {b.shape}")
    mt, *_ = np.linalg.lstsq(a, b, rcond=None)
    return mt.T
