"""Registries of the forecast stage (seed chapter 6).

``BASELINES`` (registry ``baseline``): reference forecasts a sky-imager forecast must beat,
registered by :mod:`skycast.forecast.baselines`.

Call contract of a baseline: ``method(times, ghi_wm2, issue_times, horizons_s, *, clear_sky,
**options) -> xarray.Dataset`` where ``times`` (shape (n,), tz-aware or datetime64 UTC,
strictly increasing) and ``ghi_wm2`` (shape (n,) or (n, targets), W m-2, NaN missing) are the
measurements, ``issue_times`` (shape (p,)) the forecast issue times, ``horizons_s`` (shape
(q,), s) the horizons and ``clear_sky`` a :class:`skycast.forecast.baselines.ClearSky`. The
Dataset has dims ``(issue_time, horizon[, target])``, coordinates ``issue_time``
(datetime64[ns] UTC), ``horizon`` (timedelta64[ns]) and ``horizon_s``, and variables ``ghi``
[W m-2], ``ghi_clear`` [W m-2] on ``(issue_time, horizon)`` and ``kt`` [-] (the clear-sky index
carried forward) on ``(issue_time[, target])``; NaN where the measurements give no index.
"""

from __future__ import annotations

from skycast.registry import Registry

__all__ = ["BASELINES", "get_baseline"]

BASELINES: Registry = Registry("baseline", "baseline forecast")


def get_baseline(name: str):
    """The baseline registered under ``name`` (unknown names list the valid ones)."""
    import skycast.forecast.baselines  # noqa: F401  (registers the methods)

    return BASELINES.get(name)
