"""Verify forecast cubes ``(issue_time, horizon, target)`` against observation tables.

The forecast product is a cube indexed by issue time and horizon (CONVENTIONS.md) with one
column per target (station, inverter footprint); observations are a ``(time, target)`` table.
:func:`chunk_samples` pairs one block of issue times with the observations at the valid times
``issue_time + horizon``; :func:`verify_cube` runs both accumulator passes of
:mod:`skycast.verify.accumulate` block by block on Dask (whatever scheduler is active: a
``distributed`` client, threads) and merges the states with a tree reduction.

Time grids (the seed verifies against measurements averaged on the forecast's own grid: "a
30 s average ... centered on the image capture time", section 6.5.2.1):

- ``observed_average_s=None``: every valid time must be an observation time, or lie outside
  the observation record, or be a time of the observation grid (start + k * step) whose row is
  absent. Those two are counted (``n_outside_observations``, ``n_absent_observations``) and
  their samples are missing; a valid time *between* grid points means forecasts and
  observations are on different time grids, which is an error naming the first such time;
- ``observed_average_s=30``: the observation of a valid time is the mean of the finite samples
  in ``[t - 15 s, t + 15 s)`` (any cadence; windows without samples are missing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.forecast.series import times_ns, window_mean
from skycast.times import first_unordered, to_utc
from skycast.verify import accumulate as acc
from skycast.verify.sky import sky_condition_from_cloud_fraction

__all__ = ["chunk_samples", "verify_cube", "issue_blocks", "CubeCounts"]


@dataclass
class CubeCounts:
    """Samples without an observation (they are also counted missing by the accumulator)."""

    n_outside_observations: int = 0
    n_absent_observations: int = 0

    def __add__(self, other: CubeCounts) -> CubeCounts:
        return CubeCounts(self.n_outside_observations + other.n_outside_observations,
                          self.n_absent_observations + other.n_absent_observations)


def _float(a) -> np.ndarray:
    """Floating values in their own precision (float32 stays float32: exact value tables)."""
    a = np.asarray(a)
    return a if a.dtype.kind == "f" else a.astype("float64")


def _whole_seconds(h_ns: np.ndarray) -> np.ndarray:
    if (h_ns % 1_000_000_000).any():
        bad = h_ns[(h_ns % 1_000_000_000) != 0][0] / 1e9
        raise BadInputError("forecast horizon", f"horizon {bad!r} s is not a whole number of "
                                                "seconds")
    return h_ns // 1_000_000_000


def _obs_table(observations: xr.DataArray, targets: np.ndarray | None,
               target_dim: str) -> tuple[np.ndarray, np.ndarray]:
    """``(times_ns (n,), values (n, m))`` in the forecast's target order."""
    if "time" not in observations.dims:
        raise BadInputError("observations", f"dims {observations.dims} lack 'time'")
    obs_dim = next((d for d in observations.dims if d != "time"), None)
    if targets is None:
        vals = _float(observations.transpose("time", ...).values)
        return times_ns(observations["time"].values, source="observations time"), \
            vals.reshape(vals.shape[0], -1)
    if obs_dim is None:
        raise BadInputError("observations", f"the forecast has targets along {target_dim!r} "
                            "but the observations have only a time axis")
    have = [str(s) for s in observations[obs_dim].values]
    missing = [str(t) for t in targets if str(t) not in have]
    if missing:
        raise BadInputError("observations", f"no observations for targets {missing[:5]} "
                            f"({len(missing)} of {len(targets)}; observation {obs_dim}s: "
                            f"{have[:5]}...)")
    sub = observations.isel({obs_dim: [have.index(str(t)) for t in targets]})
    vals = _float(sub.transpose("time", obs_dim).values)
    return times_ns(sub["time"].values, source="observations time"), vals


def _observed_at(t_obs: np.ndarray, vals: np.ndarray, valid: np.ndarray,
                 average_s: float | None) -> tuple[np.ndarray, CubeCounts]:
    """Observations (shape valid.shape + (m,)) at valid times (int64 ns)."""
    flat = valid.ravel()
    m = vals.shape[1]
    if average_s is not None:
        out = window_mean(t_obs.astype("datetime64[ns]"), vals, flat.astype("datetime64[ns]"),
                          window_s=average_s, align="centred")
        return out.reshape(valid.shape + (m,)), CubeCounts()
    if t_obs.size == 0:
        raise BadInputError("observations", "no observation times")
    if (np.diff(t_obs) <= 0).any():
        raise BadInputError("observations", "observation times are not strictly increasing")
    pos = np.searchsorted(t_obs, flat)
    posc = np.minimum(pos, t_obs.size - 1)
    found = t_obs[posc] == flat
    inside = (flat >= t_obs[0]) & (flat <= t_obs[-1])
    step = int(np.median(np.diff(t_obs))) if t_obs.size > 1 else 0
    absent = inside & ~found
    if absent.any():
        off = absent & (((flat - t_obs[0]) % step != 0) if step else True)
        if off.any():
            v = pd.Timestamp(int(flat[off][0]), tz="UTC").isoformat()
            raise BadInputError(
                "observations", f"forecast valid time {v} is not on the observation time grid "
                f"(every {step / 1e9:g} s from {pd.Timestamp(int(t_obs[0]), tz='UTC').isoformat()}"
                "): forecasts and observations are on different time grids; pass "
                "observed_average_s to average the observations around each valid time")
    out = np.full((flat.size, m), np.nan, dtype=vals.dtype)
    out[found] = vals[posc[found]]
    counts = CubeCounts(int((~inside).sum()) * m, int(absent.sum()) * m)
    return out.reshape(valid.shape + (m,)), counts


def chunk_samples(forecast: xr.Dataset, observations: xr.DataArray, *, variable: str = "ghi",
                  reference: str | None = None, cloud_fraction: xr.DataArray | None = None,
                  zenith_site: tuple[float, float, float] | None = None,
                  observed_average_s: float | None = None, target_dim: str = "target"
                  ) -> tuple[dict[str, np.ndarray], CubeCounts]:
    """The accumulator columns of one block of a forecast cube.

    Parameters
    ----------
    forecast : xarray.Dataset
        Dims ``(issue_time, horizon[, target])``; ``horizon`` a timedelta coordinate;
        ``variable`` (and ``reference``, the baseline's forecast) as data variables.
    observations : xarray.DataArray
        Dims ``(time[, station or target])``, the same quantity and units, UTC datetime64 times.
    variable, reference : str
        Forecast and reference variable names.
    cloud_fraction : xarray.DataArray, optional
        Cloud fraction [-] on ``issue_time`` (sky condition, table 6.2 filter).
    zenith_site : (latitude_deg, longitude_deg, altitude_m), optional
        Compute the solar zenith at each valid time for the daylight filter (zenith < 80 deg).
    observed_average_s : float, optional
        Average observations over this centred window instead of exact time matching.
    target_dim : str
        The forecast's target dimension.

    Returns
    -------
    columns : dict of ndarray
        ``horizon_s, forecast, observed[, reference, zenith_deg, sky_condition]``, flat, in
        the accumulator's group order (horizon, issues by sky condition, target); the sky
        condition codes come from ``cloud_fraction`` (:mod:`skycast.verify.sky`).
    counts : CubeCounts

    Raises
    ------
    BadInputError
        Missing dims or variables, targets without observations, different time grids.
    """
    for d in ("issue_time", "horizon"):
        if d not in forecast.dims:
            raise BadInputError("forecast", f"dims {tuple(forecast.dims)} lack {d!r}")
    if variable not in forecast:
        raise BadInputError("forecast", f"no variable {variable!r} (have "
                            f"{list(forecast.data_vars)})")
    has_t = target_dim in forecast[variable].dims
    order = ("issue_time", "horizon") + ((target_dim,) if has_t else ())
    fc = np.asarray(forecast[variable].transpose(*order).values)
    issue = times_ns(forecast["issue_time"].values, source="forecast issue_time")
    hz = forecast["horizon"].values
    h_ns = (hz.astype("timedelta64[ns]").astype("int64") if np.issubdtype(
        np.asarray(hz).dtype, np.timedelta64) else np.rint(np.asarray(hz, float) * 1e9)
        .astype("int64"))
    targets = forecast[target_dim].values if has_t else None
    t_obs, vals = _obs_table(observations, targets, target_dim)
    if not has_t and vals.shape[1] != 1:
        raise BadInputError("observations", f"{vals.shape[1]} observation columns for a "
                            "forecast without targets")
    valid = issue[:, None] + h_ns[None, :]
    obs, counts = _observed_at(t_obs, vals, valid, observed_average_s)
    if not has_t:
        fc = fc[..., None]  # obs is (issue, horizon, 1) already
    # samples in group order (horizon, then issues by sky condition, then target), so the
    # accumulator groups them without sorting
    cf = None
    perm = np.arange(fc.shape[0])
    if cloud_fraction is not None:
        cf = np.asarray(cloud_fraction.sel(issue_time=forecast["issue_time"]).values, float)
        try:
            perm = np.argsort(sky_condition_from_cloud_fraction(cf), kind="stable")
        except ValueError as exc:
            raise BadInputError("cloud_fraction", str(exc)) from None
    shape = (fc.shape[1], fc.shape[0], fc.shape[2])  # (horizon, issue, target)

    def grouped(a3: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a3.transpose(1, 0, 2)[:, perm, :]).ravel()

    def per_issue_horizon(a2: np.ndarray) -> np.ndarray:  # (issue, horizon) -> samples
        return np.broadcast_to(a2.T[:, perm, None], shape).ravel()

    cols: dict[str, np.ndarray] = {
        "horizon_s": np.broadcast_to(_whole_seconds(h_ns)[:, None, None], shape).ravel(),
        "forecast": grouped(fc), "observed": grouped(obs)}
    if reference is not None:
        if reference not in forecast:
            raise BadInputError("forecast", f"no reference variable {reference!r}")
        ref = np.asarray(forecast[reference].transpose(*order).values)
        cols["reference"] = grouped(ref if has_t else ref[..., None])
    if zenith_site is not None:
        from skycast.camera.solar import sun_position

        uniq, inv = np.unique(valid.ravel(), return_inverse=True)
        zen, _ = sun_position(to_utc(uniq.astype("datetime64[ns]"), source="valid times",
                                     timezone="UTC"), *zenith_site)
        cols["zenith_deg"] = per_issue_horizon(zen[inv].reshape(valid.shape))
    if cf is not None:
        codes = sky_condition_from_cloud_fraction(cf)[perm]
        cols["sky_condition"] = np.broadcast_to(codes[None, :, None], shape).ravel()
    return cols, counts


def _check_axes(forecast: xr.Dataset, variable: str, reference: str | None) -> None:
    """Duplicate or unordered issue times or horizons would be counted twice: refuse them."""
    for name in (variable, reference):
        if name is not None and name not in forecast:
            raise BadInputError("forecast", f"no variable {name!r} (have "
                                            f"{list(forecast.data_vars)})")
    for d in ("issue_time", "horizon"):
        if d not in forecast.dims:
            raise BadInputError("forecast", f"dims {tuple(forecast.dims)} lack {d!r}")
        v = np.asarray(forecast[d].values)
        bad = first_unordered(v)
        if bad is not None:
            i, kind = bad
            raise BadInputError("forecast", f"{kind} {d} at positions {i - 1} and {i} "
                                            f"({v[i - 1]} and {v[i]})")


def issue_blocks(forecast: xr.Dataset, block: int | None = None) -> list[slice]:
    """Slices of ``issue_time``: the Dataset's dask chunks, or blocks of ``block`` issues."""
    n = forecast.sizes["issue_time"]
    if block is None:
        chunks = forecast.chunks.get("issue_time") if forecast.chunks else None
        sizes = list(chunks) if chunks else [n]
    else:
        sizes = [block] * (n // block) + ([n % block] if n % block else [])
    out, a = [], 0
    for s in sizes:
        out.append(slice(a, a + int(s)))
        a += int(s)
    return out


def _obs_window(observations: xr.DataArray, forecast: xr.Dataset, pad_s: float) -> xr.DataArray:
    t0 = forecast["issue_time"].values.min() - np.timedelta64(int(pad_s * 1e9), "ns")
    t1 = (forecast["issue_time"].values.max() + forecast["horizon"].values.max()
          + np.timedelta64(int(pad_s * 1e9), "ns"))
    return observations.sel(time=slice(t0, t1))


def _pass1(spec_kw: dict, fc: xr.Dataset, obs: xr.DataArray, kw: dict):
    cols, counts = chunk_samples(fc.load(), obs.load(), **kw)
    st = acc.init(**spec_kw)
    acc.accumulate(st, **cols)
    return st, counts


def _merge1(a, b):
    return acc.merge(a[0], b[0]), a[1] + b[1]


def _pass2(sp: acc.SecondPass, fc: xr.Dataset, obs: xr.DataArray, kw: dict) -> dict:
    cols, _ = chunk_samples(fc.load(), obs.load(), **kw)
    return acc.accumulate_second(sp.empty(), **cols).sums


def _tree(items: list, fn) -> Any:
    import dask

    f = dask.delayed(fn, pure=True)
    while len(items) > 1:
        items = [f(items[i], items[i + 1]) if i + 1 < len(items) else items[i]
                 for i in range(0, len(items), 2)]
    return items[0]


def verify_cube(forecast: xr.Dataset, observations: xr.DataArray, *, variable: str = "ghi",
                reference: str | None = None, metrics=None, by_sky_condition: bool = False,
                cloud_fraction: xr.DataArray | None = None,
                zenith_site: tuple[float, float, float] | None = None,
                max_zenith_deg: float = 80.0, observed_average_s: float | None = None,
                target_dim: str = "target", block: int | None = None, units: str = "W m-2",
                ) -> tuple[xr.Dataset, CubeCounts]:
    """Verify a forecast cube block by block on Dask and merge the accumulators.

    Parameters
    ----------
    forecast : xarray.Dataset
        Dims ``(issue_time, horizon[, target])`` (numpy- or dask-backed).
    observations : xarray.DataArray
        Dims ``(time[, station or target])``.
    variable, reference, cloud_fraction, zenith_site, observed_average_s, target_dim
        As in :func:`chunk_samples`.
    metrics, by_sky_condition, max_zenith_deg, units
        As in :func:`skycast.verify.accumulate.init`.
    block : int, optional
        Issue times per block (default: the Dataset's dask chunks along ``issue_time``, or
        one block).

    Returns
    -------
    result : xarray.Dataset
        :func:`skycast.verify.accumulate.finish`'s metrics ``(horizon, sky_condition)``.
    counts : CubeCounts
        Samples without an observation.
    """
    import dask

    spec_kw = {"metrics": metrics, "reference": reference is not None,
               "by_sky_condition": by_sky_condition, "max_zenith_deg": max_zenith_deg,
               "units": units}
    acc.init(**spec_kw)  # validates the metric names before any work
    _check_axes(forecast, variable, reference)
    kw = {"variable": variable, "reference": reference, "cloud_fraction": cloud_fraction,
          "zenith_site": zenith_site, "observed_average_s": observed_average_s,
          "target_dim": target_dim}
    pad = (observed_average_s or 0.0)
    blocks = []
    for sl in issue_blocks(forecast, block):
        fc = forecast.isel(issue_time=sl)
        bkw = dict(kw)  # each block carries only its own cloud fractions
        if cloud_fraction is not None:
            bkw["cloud_fraction"] = cloud_fraction.sel(issue_time=fc["issue_time"])
        blocks.append((fc, _obs_window(observations, fc, pad), bkw))
    p1 = dask.delayed(_pass1, pure=True)
    states = [p1(spec_kw, fc, ob, bkw) for fc, ob, bkw in blocks]
    state, counts = dask.compute(_tree(states, _merge1))[0]
    second = None
    if acc.needs_second_pass(state):
        sp = acc.second_pass(state)
        sp_d = dask.delayed(sp)
        p2 = dask.delayed(_pass2, pure=True)
        sums = [p2(sp_d, fc, ob, bkw) for fc, ob, bkw in blocks]
        total = dask.compute(_tree(sums, acc.merge_second_sums))[0]
        second = acc.SecondPass(sp.spec, sp.lookup, sp.lines, total)
    res = acc.finish(state, second)
    res.attrs.update({"n_outside_observations": counts.n_outside_observations,
                      "n_absent_observations": counts.n_absent_observations})
    return res, counts
