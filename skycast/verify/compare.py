"""The instrument comparison of seed chapter 7 as a pure function over forecast and
observation tables: paired samples, per-horizon skill and correlation with block-bootstrap
intervals for each instrument and for their difference, and the per-day table 6.3.

Two or more instruments forecast the same quantity (the clear-sky index of a plant, eq. 7.1a)
at the same issue times and horizons. Each instrument's forecast table is an
``xarray.Dataset`` ``(issue_time, horizon[, target])`` with the forecast ``variable`` and the
reference forecast (persistence, ``reference``); the observation table an
``xarray.DataArray`` ``(time[, target])``. The samples are paired: a (issue, horizon, target)
sample counts for every instrument only when the observation, the reference and every
instrument's forecast are finite, so every figure and difference is over the same samples.

pySTEPS pattern, so that months are verified chunk by chunk (a day at a time, on Dask or in a
loop) and merged: :func:`compare_init`, :func:`compare_accumulate`, :func:`compare_merge`,
:func:`compare_compute`; :func:`compare_instruments` does all four over one set of tables.
The state is :class:`skycast.verify.blocks.BlockState` (per-hour block sums).

References
----------
Urquhart, B. (2014), chapter 7 (sections 7.3.4-7.3.5, eq. 7.2; figures 7.4 and 7.8), table
6.3 and section 6.5.2.1 (nMAE over solar zenith < 80 deg).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.verify import blocks as vb
from skycast.verify.cube import chunk_samples

__all__ = ["Comparison", "REFERENCE", "compare_init", "compare_accumulate", "compare_merge",
           "compare_compute", "compare_instruments"]

REFERENCE = "persistence"


@dataclass(frozen=True)
class Comparison:
    """Result of :func:`compare_compute`.

    Attributes
    ----------
    intervals : DataFrame
        ``horizon_s, metric (skill | pearson), forecast (an instrument, "persistence" or
        "A - B"), estimate, lo, hi, n, n_blocks, n_resamples_defined``
        (:func:`skycast.verify.blocks.bootstrap`).
    curves : DataFrame
        ``horizon_s, forecast, n, n_blocks, mean_observed, mbe, mae, rmse, nmae, pearson,
        skill`` over all blocks (:func:`skycast.verify.blocks.point_metrics`).
    table_6_3 : DataFrame
        One row per day and ``all days``: nMAE (fraction) of each instrument (``<label> SI
        <m> min``) and of persistence (``P <m> min``) at the table horizons.
    settings : dict
        Block length, resamples, confidence, seed, labels, pairs.
    """

    intervals: pd.DataFrame
    curves: pd.DataFrame
    table_6_3: pd.DataFrame
    settings: dict


def compare_init(labels: Sequence[str], *, block_s: float = 3600.0) -> vb.BlockState:
    """An empty comparison state for the instruments ``labels`` (and persistence)."""
    labels = [str(x) for x in labels]
    if len(labels) < 2:
        raise BadInputError("labels", f"a comparison needs two or more instruments, got {labels}")
    if REFERENCE in labels:
        raise BadInputError("labels", f"{REFERENCE!r} is the reference's name; rename the "
                            "instrument")
    return vb.init([*labels, REFERENCE], block_s=block_s)


def _common_issue_times(forecasts: Mapping[str, xr.Dataset]) -> np.ndarray:
    common = None
    for label, fc in forecasts.items():
        if "issue_time" not in fc.dims:
            raise BadInputError(f"forecast {label}", f"dims {tuple(fc.dims)} lack 'issue_time'")
        it = np.asarray(fc["issue_time"].values, "datetime64[ns]")
        common = it if common is None else np.intersect1d(common, it)
    return np.sort(common)


def compare_accumulate(state: vb.BlockState, forecasts: Mapping[str, xr.Dataset],
                       observations: xr.DataArray, *, variable: str = "kt",
                       reference: str = "kt_persistence",
                       zenith_site: tuple[float, float, float] | None = None,
                       max_zenith_deg: float = 80.0,
                       observed_average_s: float | None = 30.0) -> dict:
    """Add one chunk of forecast tables to ``state`` (in place).

    Parameters
    ----------
    state : BlockState
        From :func:`compare_init` (or merged states).
    forecasts : mapping label -> xarray.Dataset
        Every instrument of the state: dims ``(issue_time, horizon[, target])`` with
        ``variable`` and ``reference``; the same horizons and targets. Only the issue times
        common to all instruments are used.
    observations : xarray.DataArray
        Measured ``variable`` ``(time[, target])`` over the valid times.
    variable, reference : str
        Forecast and reference variable names (``kt`` and ``kt_persistence``: eq. 7.1a).
    zenith_site : (latitude_deg, longitude_deg, altitude_m), optional
        Leave out samples whose valid time has the sun at or beyond ``max_zenith_deg``
        (section 6.5.2.1).
    observed_average_s : float, optional
        Observations averaged over this centred window [s] (30 s: one image interval).

    Returns
    -------
    dict
        ``{"n_issue_times": common issues, "n_issue_times_dropped": {label: issues of that
        instrument not common to all}, "n_samples": paired samples added,
        "reference_max_abs_difference": largest |reference_a - reference_b| between
        instruments (persistence from the same measurements: 0)}``.

    Raises
    ------
    BadInputError
        An instrument missing, different horizons or targets, missing variables.
    """
    labels = [n for n in state.names if n != REFERENCE]
    missing = [x for x in labels if x not in forecasts]
    extra = [x for x in forecasts if x not in labels]
    if missing or extra:
        raise BadInputError("forecasts", f"instruments {sorted(forecasts)} do not match the "
                            f"comparison's {labels}")
    common = _common_issue_times(forecasts)
    dropped = {k: int(fc.sizes["issue_time"] - common.size) for k, fc in forecasts.items()}
    out = {"n_issue_times": int(common.size), "n_issue_times_dropped": dropped,
           "n_samples": 0, "reference_max_abs_difference": 0.0}
    if common.size == 0:
        return out
    first = forecasts[labels[0]]
    cols: dict[str, np.ndarray] = {}
    refs = []
    base = None
    for k in labels:
        fc = forecasts[k]
        for name in (variable, reference):
            if name not in fc:
                raise BadInputError(f"forecast {k}", f"no variable {name!r} (has "
                                    f"{sorted(fc.data_vars)[:12]})")
        for coord in ("horizon", "target"):
            if coord in first.coords and not np.array_equal(
                    np.asarray(fc[coord].values), np.asarray(first[coord].values)):
                raise BadInputError(f"forecast {k}", f"its {coord} values differ from "
                                    f"{labels[0]}'s: the instruments must forecast the same "
                                    f"{coord}s")
        sub = fc[[variable, reference]].sel(issue_time=common)
        c, _ = chunk_samples(sub, observations, variable=variable, reference=reference,
                             zenith_site=zenith_site if base is None else None,
                             observed_average_s=observed_average_s)
        if base is None:
            base = c
        cols[k] = c["forecast"]
        refs.append(c["reference"])
    ref = refs[0]
    for r in refs[1:]:
        both = np.isfinite(ref) & np.isfinite(r)
        if both.any():
            out["reference_max_abs_difference"] = max(out["reference_max_abs_difference"],
                                                      float(np.abs(ref[both] - r[both]).max()))
    # every forecast's reference must be known: a sample without persistence is dropped
    for r in refs[1:]:
        ref = np.where(np.isfinite(r), ref, np.nan)
    n_h = first.sizes["horizon"]
    n_t = base["forecast"].size // (n_h * common.size)
    issue = np.broadcast_to(common[None, :, None], (n_h, common.size, n_t)).ravel()
    obs = base["observed"].astype(float)
    if zenith_site is not None:
        obs = np.where(base["zenith_deg"] < max_zenith_deg, obs, np.nan)
    fcs = {**cols, REFERENCE: ref}
    ok = np.isfinite(obs)
    for v in fcs.values():
        ok &= np.isfinite(v)
    out["n_samples"] = int(ok.sum())
    vb.accumulate(state, issue_time=issue, horizon_s=base["horizon_s"], observed=obs,
                  forecasts=fcs)
    return out


def compare_merge(a: vb.BlockState, b: vb.BlockState) -> vb.BlockState:
    """Merge two comparison states (any order, any grouping)."""
    return vb.merge(a, b)


def _table_6_3(state: vb.BlockState, labels: Sequence[str], horizons_s: Sequence[int]
               ) -> pd.DataFrame:
    days = sorted({str(state.block_start(b).date()) for b in state.blocks})
    rows = []
    for day in [*days, "all days"]:
        st = state if day == "all days" else vb.select_blocks(
            state, lambda t, day=day: str(t.date()) == day)
        pm = vb.point_metrics(st).set_index(["forecast", "horizon_s"])
        row: dict = {"day": day}
        for h in horizons_s:
            m = int(h) // 60
            for k in labels:
                row[f"{k} SI {m} min"] = (float(pm.loc[(k, int(h)), "nmae"])
                                          if (k, int(h)) in pm.index else np.nan)
            row[f"P {m} min"] = (float(pm.loc[(REFERENCE, int(h)), "nmae"])
                                 if (REFERENCE, int(h)) in pm.index else np.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def compare_compute(state: vb.BlockState, *, pairs: Sequence[tuple[str, str]] | None = None,
                    table_horizons_s: Sequence[int] = (300, 600, 900),
                    n_resamples: int = 2000, confidence: float = 0.9,
                    seed: int = 20141103) -> Comparison:
    """Tables and curves of a merged comparison state.

    Parameters
    ----------
    state : BlockState
    pairs : sequence of (a, b), optional
        Differences ``a - b`` (default: every pair of instruments in their order).
    table_horizons_s : sequence of int
        Horizons [s] of table 6.3 (5, 10, 15 min in the seed).
    n_resamples, confidence, seed
        Of the block bootstrap (:func:`skycast.verify.blocks.bootstrap`).
    """
    labels = [n for n in state.names if n != REFERENCE]
    if pairs is None:
        pairs = [(a, b) for i, a in enumerate(labels) for b in labels[i + 1:]]
    iv = vb.bootstrap(state, reference=REFERENCE, pairs=pairs, n_resamples=n_resamples,
                      confidence=confidence, seed=seed)
    curves = vb.point_metrics(state, reference=REFERENCE)
    settings = {"block_s": state.block_s, "n_blocks": len(state.blocks),
                "n_resamples": n_resamples, "confidence": confidence, "seed": seed,
                "instruments": labels, "pairs": [f"{a} - {b}" for a, b in pairs],
                "reference": REFERENCE, "interval": "percentile, non-overlapping blocks "
                "of issue time drawn with replacement, the same draw for every horizon and "
                "instrument"}
    return Comparison(iv, curves, _table_6_3(state, labels, table_horizons_s), settings)


def compare_instruments(forecasts: Mapping[str, xr.Dataset], observations: xr.DataArray, *,
                        variable: str = "kt", reference: str = "kt_persistence",
                        zenith_site: tuple[float, float, float] | None = None,
                        observed_average_s: float | None = 30.0, block_s: float = 3600.0,
                        **compute) -> tuple[Comparison, dict]:
    """:func:`compare_init`, :func:`compare_accumulate` and :func:`compare_compute` over one
    set of tables; returns the comparison and the accumulate counts."""
    st = compare_init(list(forecasts), block_s=block_s)
    counts = compare_accumulate(st, forecasts, observations, variable=variable,
                                reference=reference, zenith_site=zenith_site,
                                observed_average_s=observed_average_s)
    return compare_compute(st, **compute), counts
