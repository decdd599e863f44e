"""The cloud height a forecast uses at an issue time: the fallback ladder over past data only.

A forecast (seed chapter 6) maps a camera's cloud classes onto a plane at the cloud base
height, so every issue needs a height known at that moment. The sources, in order:

1. ``product``: the latest positive lowest-layer height of a stereo ``height/<pair>`` product
   (seed chapter 5) at or before the issue, within ``max_age_s``;
2. ``ceilometer``: the median positive cloud base of the ceilometer records in the
   ``max_age_s`` before the issue (all ranges of a multi-range record pooled);
3. ``configured``: the given ``height_m`` (labelled "no recent measurement");
4. ``stale``: the last height either source saw within ``stale_age_s`` before the issue (a
   ceilometer that sees clear sky overhead for half an hour does not make the clouds around
   it heightless), labelled with its age;
5. none: NaN (the issue gets no cloud map; the forecast flags it ``no_height``).

A fixed height skips the ladder. Nothing after the issue time is ever read.

References
----------
Urquhart, B. (2014). Development of a sky imaging system for short-term solar power forecasting.
PhD dissertation, UC San Diego, sections 5.1 and 6.2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["HeightSeries", "height_series", "height_at", "map_height_at", "ASSUMED_MAP_HEIGHT_M"]

ASSUMED_MAP_HEIGHT_M = 1500.0
"""Height of the motion stage's cloud map when nothing was measured before a block [m] (the
forecast rescales the motion to its own height; only speed limits in m s-1 depend on it)."""


class HeightSeries(NamedTuple):
    """Heights of one source: ``time_ns`` (n,) int64 sorted, ``height_m`` (n, k) float [m
    above the reference camera], ``name`` (how a result names its source)."""

    time_ns: np.ndarray
    height_m: np.ndarray
    name: str


def height_series(time_ns, height_m, name: str) -> HeightSeries:
    """A :class:`HeightSeries` sorted by time, heights as (n, k) float."""
    t = np.asarray(time_ns, dtype=np.int64).ravel()
    v = np.asarray(height_m, dtype=float).reshape(t.size, -1)
    o = np.argsort(t, kind="stable")
    return HeightSeries(t[o], v[o], str(name))


def _positive(w: np.ndarray) -> np.ndarray:
    return np.isfinite(w) & (w > 0)


def height_at(time_ns: int, *, product: HeightSeries | None = None,
              ceilometer: HeightSeries | None = None, height_m: float | None = None,
              fixed_m: float | None = None, max_age_s: float = 1800.0,
              stale_age_s: float = 10800.0) -> tuple[float, str]:
    """The cloud height at an issue time and its source (module docstring).

    Parameters
    ----------
    time_ns : int
        Issue time, UTC ns.
    product, ceilometer : HeightSeries, optional
        Stereo heights (first column used: the lowest layer) and ceilometer cloud bases.
    height_m : float, optional
        Configured fallback height [m].
    fixed_m : float, optional
        A fixed height [m]: returned as ``configured`` without the ladder.
    max_age_s, stale_age_s : float
        Age limits [s] of a recent and of a stale measurement (``stale_age_s`` is at least
        ``max_age_s``).

    Returns
    -------
    height_m : float
        [m above the reference camera]; NaN when no source has one.
    source : str
        ``configured``, the series' name, ``configured (no recent measurement)``,
        ``<name> (last seen N min before)`` or ``none``.
    """
    if fixed_m is not None:
        return float(fixed_m), "configured"
    t = int(time_ns)
    max_ns = int(max_age_s * 1e9)
    stale_ns = int(max(stale_age_s, max_age_s) * 1e9)
    if product is not None:
        tt, vv, name = product
        i = int(np.searchsorted(tt, t, side="right")) - 1
        while i >= 0 and t - tt[i] <= max_ns:
            h = vv[i, 0]
            if np.isfinite(h) and h > 0:
                return float(h), name
            i -= 1
    if ceilometer is not None:
        tt, vv, name = ceilometer
        lo = int(np.searchsorted(tt, t - max_ns, side="left"))
        hi = int(np.searchsorted(tt, t, side="right"))
        w = vv[lo:hi].ravel()
        w = w[_positive(w)]
        if w.size:
            return float(np.median(w)), name
    if height_m is not None:
        return float(height_m), "configured (no recent measurement)"
    for src in (product, ceilometer):  # the last one seen, up to stale_age_s old
        if src is None:
            continue
        tt, vv, name = src
        lo = int(np.searchsorted(tt, t - stale_ns, side="left"))
        hi = int(np.searchsorted(tt, t, side="right"))
        if hi <= lo:
            continue
        w = vv[lo:hi]
        ok = np.flatnonzero(_positive(w).any(axis=1))
        if ok.size:
            row = w[ok[-1]]
            age_min = (t - tt[lo + ok[-1]]) / 6e10
            return float(np.median(row[_positive(row)])), \
                f"{name} (last seen {age_min:.0f} min before)"
    return float("nan"), "none"


def map_height_at(time_ns: int, *, ceilometer: HeightSeries | None = None,
                  fixed_m: float | None = None, max_age_s: float = 1800.0,
                  stale_age_s: float = 10800.0,
                  assumed_m: float = ASSUMED_MAP_HEIGHT_M) -> tuple[float, str]:
    """The height to map a block of images at for cloud motion (seed section 4.3), from data
    at or before the block's first image only.

    The ladder of :func:`height_at` over the ceilometer (recent median, then the last one seen
    up to ``stale_age_s`` before); where it has nothing, ``assumed_m``, labelled. Motion
    speeds [m s-1] scale with the map height and the forecast rescales them to its own height
    at each issue (``map_height_m`` of the motion product), so the map height only sets the
    speed limits of the quality control; taking it from the past keeps a later measurement
    from changing an earlier motion estimate.

    Returns
    -------
    height_m : float [m above the camera], rounded to 10 m (blocks share map projections)
    source : str
    """
    h, src = height_at(int(time_ns), ceilometer=ceilometer, fixed_m=fixed_m,
                       max_age_s=max_age_s, stale_age_s=stale_age_s)
    if not np.isfinite(h):
        return float(assumed_m), f"assumed {assumed_m:g} m (no cloud height before the block)"
    if fixed_m is not None:
        return float(h), src
    return float(max(10.0, round(h / 10.0) * 10.0)), src
