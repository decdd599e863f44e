"""Chunk preparation of the verification accumulators (internal to skycast.verify).

:func:`prepare` checks and flattens one chunk's sample columns (broadcasting, whole-second
horizons, the daylight filter, sky conditions, missing values); :func:`layout` groups the
samples by ``(horizon, sky condition)``, without sorting when they arrive grouped (as
:func:`skycast.verify.cube.chunk_samples` delivers them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from skycast.errors import BadInputError
from skycast.verify.sky import CONDITION_NAMES, sky_condition_from_cloud_fraction

__all__ = ["ALL", "CONDITIONS", "Chunk", "Layout", "prepare", "layout", "broadcast"]

ALL = "all"
#: condition labels in result order (``all`` first: the merge of the others)
CONDITIONS = (ALL, "clear", "partly_cloudy", "overcast", "unclassified")
_CODE_TO_NAME = dict(CONDITION_NAMES)


@dataclass
class Chunk:
    """One chunk's samples, flattened, with their group labels."""

    h: np.ndarray           # int64 horizon_s per sample
    cond: np.ndarray        # condition name index into CONDITIONS per sample
    zen_ok: np.ndarray      # bool: inside the zenith limit (True without zenith)
    zen_nan: np.ndarray     # bool: zenith given but NaN
    core_ok: np.ndarray     # bool: usable for the core block
    cols: dict[str, np.ndarray]


def _horizons(h: Any) -> np.ndarray:
    a = np.asarray(h)
    if a.dtype.kind in "iu":
        return a.astype("int64", copy=False)
    if np.issubdtype(a.dtype, np.timedelta64):
        a = a.astype("timedelta64[ns]").astype("int64") / 1e9
    a = np.asarray(a, dtype="float64")
    if not np.isfinite(a).all():
        raise BadInputError("horizon_s", "horizons must be finite")
    r = np.rint(a)
    if (np.abs(a - r) > 1e-6).any():
        raise BadInputError("horizon_s", f"horizon {a[np.abs(a - r) > 1e-6][0]!r} s is not a "
                                         "whole number of seconds")
    return r.astype("int64")


def prepare(spec: Any, horizon_s, forecast, observed, reference, zenith_deg,
            cloud_fraction, sky_condition, forecast_kt, observed_kt) -> Chunk:
    """Check and flatten one chunk's columns (``spec``: the accumulator's VerifySpec)."""
    given = {"horizon_s": horizon_s, "forecast": forecast, "observed": observed}
    if spec.reference:
        if reference is None:
            raise BadInputError("reference", "this accumulator was made with reference=True; "
                                             "pass the reference forecast")
        given["reference"] = reference
    elif reference is not None:
        raise BadInputError("reference", "this accumulator was made with reference=False")
    for name, v in (("zenith_deg", zenith_deg), ("cloud_fraction", cloud_fraction),
                    ("sky_condition", sky_condition), ("forecast_kt", forecast_kt),
                    ("observed_kt", observed_kt)):
        if v is not None:
            given[name] = v
    cols = {k: a.ravel() for k, a in broadcast(given).items()}
    for k in ("forecast", "observed", "reference"):
        if k in cols and cols[k].dtype.kind != "f":
            try:
                cols[k] = cols[k].astype("float64")
            except (TypeError, ValueError):
                raise BadInputError(k, f"values are not numbers (dtype {cols[k].dtype})"
                                    ) from None
    n = cols["forecast"].size
    h = _horizons(cols.pop("horizon_s"))
    if "zenith_deg" in cols:
        z = np.asarray(cols["zenith_deg"], dtype="float64")
        zen_nan = ~np.isfinite(z)
        zen_ok = np.isfinite(z) & (z < spec.max_zenith_deg)
    else:
        zen_nan = np.zeros(n, bool)
        zen_ok = np.ones(n, bool)
    if spec.by_sky_condition:
        if "sky_condition" in cols:
            codes = np.asarray(cols["sky_condition"])
        elif "cloud_fraction" in cols:
            try:
                codes = sky_condition_from_cloud_fraction(cols["cloud_fraction"])
            except ValueError as exc:
                raise BadInputError("cloud_fraction", str(exc)) from None
        else:
            raise BadInputError("sky_condition", "by_sky_condition needs cloud_fraction or "
                                                 "sky_condition")
        cond = _condition_index(codes)
    else:
        cond = np.zeros(n, dtype="int64")
    fin = np.isfinite(cols["forecast"]) & np.isfinite(cols["observed"])
    if spec.reference:
        fin &= np.isfinite(cols["reference"])
    return Chunk(h, cond, zen_ok, zen_nan, fin & zen_ok, cols)


_COND_LUT = np.full(256, -1, dtype="int64")
for _code, _name in _CODE_TO_NAME.items():
    _COND_LUT[_code] = CONDITIONS.index(_name)


def _condition_index(codes: np.ndarray) -> np.ndarray:
    """Index into CONDITIONS of sky condition codes (0, 1, 2, 255)."""
    if codes.dtype.kind not in "iu" or (codes.size and (codes.min() < 0 or codes.max() > 255)):
        bad = codes.ravel()[0] if codes.dtype.kind not in "iu" else (
            codes[(codes < 0) | (codes > 255)][0])
        raise BadInputError("sky_condition", f"unknown sky condition code {bad!r} (0 clear, "
                                             "1 partly cloudy, 2 overcast, 255 unclassified)")
    cond = _COND_LUT[codes]
    if (cond < 0).any():
        bad = codes[cond < 0][0]
        raise BadInputError("sky_condition", f"unknown sky condition code {bad!r} (0 clear, "
                                             "1 partly cloudy, 2 overcast, 255 unclassified)")
    return cond


def broadcast(given: dict[str, Any]) -> dict[str, np.ndarray]:
    try:
        arrs = np.broadcast_arrays(*[np.asarray(v) for v in given.values()])
    except ValueError:
        shapes = {k: np.shape(v) for k, v in given.items()}
        raise BadInputError("samples", f"columns do not broadcast to one shape: {shapes}"
                            ) from None
    return dict(zip(given, arrs, strict=True))


@dataclass
class Layout:
    """A chunk's samples grouped by key, computed once per chunk.

    ``order`` permutes the samples into groups (None: they already are, as cube chunks are);
    ``starts``/``stops`` bound each group in that order and ``keys`` name them; ``ok`` marks,
    in that order, the samples usable for the core block.
    """

    keys: list[tuple[int, str]]
    order: np.ndarray | None
    starts: np.ndarray
    stops: np.ndarray
    ok: np.ndarray
    all_ok: bool

    def per_group(self, mask: np.ndarray) -> np.ndarray:
        """Count of ``mask`` (per sample, original order) in each group."""
        m = mask if self.order is None else mask[self.order]
        if m.size == 0:
            return np.zeros(0, "int64")
        return np.add.reduceat(m.astype("int64"), self.starts)

    def selectors(self):
        """``(key, selector)`` per group: the group's usable samples as a slice or an index
        array into the chunk's columns (taken one group at a time: cache-friendly)."""
        for key, a, b in zip(self.keys, self.starts, self.stops, strict=True):
            if self.order is None:
                sel = slice(int(a), int(b)) if self.all_ok else (
                    np.flatnonzero(self.ok[a:b]) + a)
            else:
                sel = self.order[a:b] if self.all_ok else self.order[a:b][self.ok[a:b]]
            yield key, sel


def layout(ch: Chunk) -> Layout:
    h, c = ch.h, ch.cond
    n = h.size
    if n == 0:
        z = np.zeros(0, "int64")
        return Layout([], None, z, z, np.zeros(0, bool), True)
    cut = np.flatnonzero((h[1:] != h[:-1]) | (c[1:] != c[:-1])) + 1
    starts = np.concatenate([[0], cut])
    hs_, cs_ = h[starts], c[starts]
    grouped = ((hs_[1:] > hs_[:-1]) | ((hs_[1:] == hs_[:-1]) & (cs_[1:] > cs_[:-1]))).all()
    order = None
    if not grouped:
        lo, hi = int(h.min()), int(h.max())
        if hi - lo < 10_000_000:  # a look-up table instead of a sort
            present = np.bincount(h - lo) > 0
            hidx = (np.cumsum(present) - 1)[h - lo]
        else:
            hidx = np.unique(h, return_inverse=True)[1]
        gid = hidx.astype("int64") * len(CONDITIONS) + c
        order = np.argsort(gid, kind="stable")
        g = gid[order]
        cut = np.flatnonzero(g[1:] != g[:-1]) + 1
        starts = np.concatenate([[0], cut])
        hs_, cs_ = h[order[starts]], c[order[starts]]
    stops = np.concatenate([starts[1:], [n]])
    keys = [(int(hh), CONDITIONS[int(cc)]) for hh, cc in zip(hs_, cs_, strict=True)]
    ok = ch.core_ok if order is None else ch.core_ok[order]
    return Layout(keys, order, starts, stops, ok, bool(ok.all()))
