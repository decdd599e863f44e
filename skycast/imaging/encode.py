"""Store HDR radiance as uint16 with a CF ``scale_factor`` (seed section 2.4.1).

The USI stores each HDR composite losslessly as 16-bit integers: three 12-bit exposures scaled to
the longest (ratio 16) reach at most ``4095 * 16 = 65520`` counts (a few percent more after a
flat-field division by gains below 1, or after a colour-correction matrix, so the default scale
factor adapts to the image maximum). :func:`to_uint16` generalises
this: ``stored = round(radiance / scale_factor)`` with ``radiance = stored * scale_factor``
(the CF convention, so ``scale_factor`` can be written as a variable attribute).

Precision: the quantisation step is ``scale_factor``, so the error is at most
``scale_factor / 2``. With the default choice, ``scale_factor = max(finite radiance) / 65534``,
which for a 12-bit, ratio-16 bracket is <= 1.0 count: below the 3.6-count read noise of a single
frame and far below the shot noise of all but the darkest pixels (seed sec. 2.5.6). The relative
error is below 1e-3 for every value above 1/65 of the image maximum.

Missing values (NaN) are stored as :data:`FILL_VALUE` (65535, CF ``_FillValue``) and decode to
NaN. Negative values (a dark-corrected signal slightly below the dark level, from read noise) are
stored as 0.
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._kernels import HAVE_NUMBA
from skycast.registry import Registry

if HAVE_NUMBA:
    from skycast.imaging._kernels import encode_uint16

__all__ = ["FILL_VALUE", "MAX_CODE", "ENGINES", "to_uint16", "from_uint16"]

FILL_VALUE = 65535
"""uint16 code of a missing (NaN) value (CF ``_FillValue``)."""
MAX_CODE = 65534
"""Largest code used for data."""

ENGINES: Registry = Registry("encode-engine", "uint16 encoding engine")
"""Engines of :func:`to_uint16`: each takes the contiguous float32 (rows, cols) radiance and
the inverse scale factor and returns uint16 codes of the same shape (round half to even,
negative -> 0, NaN -> FILL_VALUE)."""


@ENGINES.register("numpy")
def _encode_numpy(x2: np.ndarray, inv: float) -> np.ndarray:
    """Reference numpy encoding."""
    finite = np.isfinite(x2)
    codes = np.rint(np.clip(np.where(finite, x2, 0) * inv, 0, MAX_CODE)).astype(np.uint16)
    codes[~finite] = FILL_VALUE
    return codes


if HAVE_NUMBA:

    @ENGINES.register("numba")
    def _encode_numba(x2: np.ndarray, inv: float) -> np.ndarray:
        """Fused multi-threaded numba encoding."""
        out = np.empty(x2.shape, np.uint16)
        encode_uint16(x2, inv, float(MAX_CODE), np.uint16(FILL_VALUE), out)
        return out


def to_uint16(
    radiance, *, scale_factor: float | None = None, engine: str = "auto"
) -> tuple[np.ndarray, float]:
    """Encode radiance as uint16 codes and a scale factor.

    Parameters
    ----------
    radiance : array, float [any linear unit, e.g. counts at the longest exposure]
    scale_factor : float, optional
        Unit value of one code. Default: ``max(finite radiance) / 65534`` (or 1.0 for an image
        that is all zero or NaN). Pass a fixed value (e.g. 1.0 for 12-bit ratio-16 brackets, so
        codes are counts) to keep codes comparable between images.

    Returns
    -------
    codes : uint16 array like ``radiance``
    scale_factor : float, ``radiance ~= codes * scale_factor``

    Raises
    ------
    BadInputError
        On infinite values, a non-positive scale factor, or values that would overflow
        65534 codes with the given scale factor.

    Notes
    -----
    ``engine`` picks the implementation: 'numba' (fused, multi-threaded), 'numpy' (the
    reference) or 'auto'; both round half to even.
    """
    x = np.asarray(radiance, dtype=np.float32)
    encode = ENGINES.get("numba" if "numba" in ENGINES else "numpy") if engine == "auto" \
        else ENGINES.get(engine)
    x2 = np.ascontiguousarray(x)
    x2 = x2.reshape(x2.shape[0], -1) if x2.ndim >= 2 else x2.reshape(1, -1)
    vmax = vmin = 0.0
    if x2.size:
        vmax, vmin = float(x2.max()), float(x2.min())  # fast path: no NaN
        if np.isnan(vmax) or np.isnan(vmin):
            vals = x2[~np.isnan(x2)]
            vmax = float(vals.max()) if vals.size else 0.0
            vmin = float(vals.min()) if vals.size else 0.0
    if np.isinf(vmax) or np.isinf(vmin):
        raise BadInputError("to_uint16", "radiance holds infinite values")
    vmax = max(vmax, 0.0)
    if scale_factor is None:
        scale_factor = vmax / MAX_CODE if vmax > 0 else 1.0
    scale_factor = float(scale_factor)
    if not np.isfinite(scale_factor) or scale_factor <= 0:
        raise BadInputError("to_uint16", f"scale_factor must be positive, got {scale_factor}")
    if vmax / scale_factor > MAX_CODE + 0.5:
        raise BadInputError(
            "to_uint16",
            f"maximum {vmax:g} / scale_factor {scale_factor:g} exceeds {MAX_CODE} codes",
        )
    return encode(x2, 1.0 / scale_factor).reshape(x.shape), scale_factor


def from_uint16(codes, scale_factor: float) -> np.ndarray:
    """Decode uint16 codes to float32 radiance (``FILL_VALUE`` -> NaN)."""
    c = np.asarray(codes)
    if c.dtype != np.uint16:
        raise BadInputError("from_uint16", f"codes must be uint16, got {c.dtype}")
    out = c.astype(np.float32) * np.float32(scale_factor)
    out[c == FILL_VALUE] = np.nan
    return out
