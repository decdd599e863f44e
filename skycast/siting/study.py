"""The siting study end to end on in-memory data (seed appendix A): power, ramps, fronts, tables.

:func:`site_power` turns a sensor table (time, station) into the power of each candidate site at
full capacity; :func:`prepare` reduces it to :class:`~skycast.siting.optimize.SitingData`;
:func:`run_study` runs the searches of a :class:`~skycast.siting.config.SitingConfig` and returns
a :class:`StudyResult` holding everything the report shows. No file I/O here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.siting.config import SitingConfig
from skycast.siting.optimize import (
    Front,
    SitingData,
    compare_fronts,
    grid_front,
    nsga2_front,
    pick_min,
    pick_opt,
    scenario_table,
)
from skycast.siting.power import pvform_power, transpose_to_poa
from skycast.siting.ramps import AggregateRamps, ramp_rates
from skycast.times import to_utc

__all__ = [
    "site_power",
    "prepare",
    "Prepared",
    "StudyResult",
    "run_study",
    "ramp_pdfs",
    "seed_finding",
    "pareto_filename",
    "period_labels",
]


def pareto_filename(q: float) -> str:
    """File name of the front of percentile ``q``: ``pareto_p99.csv``, ``pareto_p99.99.csv``."""
    return f"pareto_p{float(q):g}.csv"


def site_power(sensors: xr.DataArray, cfg: SitingConfig) -> xr.DataArray:
    """Power of each candidate site at the full study capacity (section A.3.2).

    Parameters
    ----------
    sensors : DataArray (time, station)
        GHI or POA [W m-2], or normalised power, as ``cfg.source.variable`` says. May be
        Dask-backed; the PV model is applied chunk by chunk.
    cfg : SitingConfig

    Returns
    -------
    DataArray (time, site)
        AC power [W] of each site with all capacity there; NaN where any of its stations is
        missing.
    """
    if set(sensors.dims) != {"time", "station"}:
        raise BadInputError("sensors", f"expected dims (time, station), got {sensors.dims}")
    have = {str(s) for s in sensors["station"].values}
    cols = []
    for site in cfg.sites:
        missing = [s for s in site.stations if s not in have]
        if missing:
            raise BadInputError(f"site {site.id}", f"stations {missing} not in the sensor table "
                                f"(have {sorted(have)[:10]}...)")
        sel = sensors.sel(station=list(site.stations))
        cols.append(sel.mean("station", skipna=False))
    x = xr.concat(cols, dim="site").transpose("time", "site")
    x = x.assign_coords(site=[s.id for s in cfg.sites])
    pw = cfg.power
    cap_w = pw.capacity_kw * 1000.0
    variable = getattr(cfg.source, "variable", "ghi")
    if variable == "normalised_power":
        ref = pw.normalisation
        if ref is None:
            ref = float(sensors.sel(station=sorted({s for c in cfg.sites for s in c.stations}))
                        .max().values)
        p = (x / ref * cap_w).clip(0.0, None)
    else:
        if pw.transposition is not None and variable == "ghi":
            t = pw.transposition
            times = to_utc(x["time"].values, source="power times", timezone="UTC")
            poa = transpose_to_poa(np.asarray(x.values), times, latitude=t.latitude,
                                   longitude=t.longitude, altitude=t.altitude_m,
                                   tilt_deg=t.tilt_deg, azimuth_deg=t.azimuth_deg,
                                   model=t.model, albedo=t.albedo)
            x = x.copy(data=poa)
        kw = dict(capacity_w=cap_w, dc_ac_ratio=pw.dc_ac_ratio, gamma_pdc_per_c=pw.gamma_pdc_per_c,
                  low_irradiance_threshold_w_m2=pw.low_irradiance_threshold_w_m2,
                  temp_air_c=pw.temp_air_c, wind_speed_m_s=pw.wind_speed_m_s,
                  eta_inv_nom=pw.eta_inv_nom)
        p = xr.apply_ufunc(lambda a: pvform_power(a, **kw), x, dask="parallelized",
                           output_dtypes=[float])
    p.attrs = {"units": "W", "long_name": "AC power of the site at full study capacity"}
    return p


@dataclass
class Prepared:
    """Reduced inputs of the objectives plus what the report needs.

    Attributes
    ----------
    data : SitingData
    ramps_kw_per_s : array (n_ramps, n_sites)
    ramp_time : array (n_ramps,) datetime64[ns] (UTC)
    step_s : float
    n_samples : int
    """

    data: SitingData
    ramps_kw_per_s: np.ndarray
    ramp_time: np.ndarray
    step_s: float
    n_samples: int


def prepare(power_w: xr.DataArray, cfg: SitingConfig) -> Prepared:
    """Energy per site (eq. A.2) and site ramps (eq. A.1) at ``cfg.ramps.dt_s``.

    Time steps where a site's power is missing count as zero energy and give no ramp.
    """
    p = np.asarray(power_w.transpose("time", "site").values, dtype=np.float64)
    t = np.asarray(power_w["time"].values).astype("datetime64[ns]")
    step_s = float(np.median(np.diff(t.astype(np.int64)))) / 1e9
    r, t0 = ramp_rates(p, t, dt_s=cfg.ramps.dt_s)
    if r.shape[0] < 2:
        raise BadInputError("ramps", "fewer than two valid ramps: check dt_s and the record")
    energy_kwh = np.nansum(p, axis=0) * step_s / 3.6e6
    r_kw = r / 1000.0
    del p, r
    data = SitingData([str(s) for s in power_w["site"].values], energy_kwh,
                      AggregateRamps(r_kw))
    return Prepared(data, r_kw, t0, step_s, int(t.size))


@dataclass
class StudyResult:
    """Everything the siting report shows."""

    config: SitingConfig
    sites: list[str]
    fronts: dict[float, Front]
    fronts_two: dict[tuple[float, float], Front]
    min_front: Front
    scenarios: dict[str, np.ndarray]
    scenario_rows: list[dict]
    ramp_ratio: pd.DataFrame
    pdfs: dict[str, tuple[np.ndarray, np.ndarray]]
    seed_finding: dict
    grid: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)


def period_labels(times: np.ndarray) -> np.ndarray:
    """Period of each ramp for the ramp ratio: the month (as in figure A.6) when the record
    spans several months, else the day when it spans several days, else ``"all"``."""
    idx = pd.DatetimeIndex(times)
    months = idx.to_period("M").astype(str).to_numpy()
    if np.unique(months).size > 1:
        return months
    days = idx.to_period("D").astype(str).to_numpy()
    if np.unique(days).size > 1:
        return days
    return np.full(idx.size, "all")


def ramp_pdfs(
    prep: Prepared, scenarios: dict[str, np.ndarray], *, q: float = 99.0, n_bins: int = 40
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Probability of ramp magnitudes above each scenario's own q-th percentile (figure A.7).

    Returns
    -------
    dict name -> (bin_centres_kw_per_s, probability)
        Probabilities of each bin, scaled to sum to one over ramps above the percentile;
        logarithmic bins shared by all scenarios, at most ``n_bins`` and about the square root
        of the smallest tail sample.
    """
    mags = {}
    for name, w in scenarios.items():
        a = np.abs(prep.ramps_kw_per_s @ np.asarray(w, float))
        thr = np.percentile(a, q)
        mags[name] = a[a > thr]
    vals = np.concatenate([m for m in mags.values() if m.size]) if mags else np.empty(0)
    if vals.size == 0:
        return {k: (np.empty(0), np.empty(0)) for k in mags}
    lo = max(vals.min(), 1e-9)
    # no more bins than about the square root of the smallest tail sample
    n_min = min(m.size for m in mags.values())
    n_bins = int(np.clip(np.sqrt(max(n_min, 1)), 6, n_bins))
    edges = np.geomspace(lo, vals.max() * 1.0001, n_bins + 1)
    centres = np.sqrt(edges[:-1] * edges[1:])
    out = {}
    for name, m in mags.items():
        h, _ = np.histogram(m, bins=edges)
        out[name] = (centres, h / max(h.sum(), 1))
    return out


def seed_finding(front: Front, *, energy_drop: float = 0.03) -> dict:
    """The seed's headline on one front: ramp reduction for a small energy loss (section A.4).

    Compares the maximum-energy member with the smoothest member that keeps at least
    ``(1 - energy_drop)`` of that energy, and finds the smallest energy loss on the front that
    halves the ramp percentile. ``holds`` is True when the reduction is at least 45 % (the
    seed: "more than 50 %" for 3 %).
    """
    f = front.sorted()
    i_max = int(np.argmax(f.energy_kwh))
    e0, r0 = f.energy_kwh[i_max], f.ramps_kw_per_s[i_max, 0]
    target = (1 - energy_drop) * e0
    ok = np.flatnonzero(f.energy_kwh >= target * (1 - 1e-12))
    j = int(ok[np.argmin(f.ramps_kw_per_s[ok, 0])])
    half = np.flatnonzero(f.ramps_kw_per_s[:, 0] <= 0.5 * r0)
    loss_for_half = float(1 - f.energy_kwh[half].max() / e0) if half.size else float("nan")
    return {
        "percentile": f.percentiles[0],
        "max_energy_kwh": float(e0),
        "ramp_at_max_energy_kw_per_s": float(r0),
        "energy_drop_target": energy_drop,
        "energy_at_design_kwh": float(f.energy_kwh[j]),
        "energy_drop": float(1 - f.energy_kwh[j] / e0),
        "ramp_at_design_kw_per_s": float(f.ramps_kw_per_s[j, 0]),
        "ramp_reduction": float(1 - f.ramps_kw_per_s[j, 0] / r0),
        "energy_drop_for_half_ramp": loss_for_half,
        "holds": bool(1 - f.ramps_kw_per_s[j, 0] / r0 >= 0.45),
    }


def run_study(prep: Prepared, cfg: SitingConfig, *, progress=None) -> StudyResult:
    """Run every search of ``cfg.study`` on prepared data (sections A.3.3-A.4).

    Parameters
    ----------
    prep : Prepared
    cfg : SitingConfig
    progress : callable, optional
        Called with a short message as each search finishes.

    Returns
    -------
    StudyResult
    """
    import time

    st = cfg.study
    data = prep.data
    J = len(data.sites)
    say = progress or (lambda msg: None)
    timings = {}
    fronts = {}
    for q in st.percentiles:
        t = time.perf_counter()
        fronts[float(q)] = nsga2_front(data, (q,), population=st.population,
                                       generations=st.generations, seed=st.seed)
        timings[f"nsga2_p{q:g}"] = time.perf_counter() - t
        say(f"front p{q:g}: {len(fronts[float(q)].energy_kwh)} members")
    fronts_two = {}
    for pair in st.two_percentile:
        t = time.perf_counter()
        fronts_two[tuple(pair)] = nsga2_front(data, pair, population=st.population,
                                              generations=st.generations, seed=st.seed)
        timings[f"nsga2_p{pair[0]:g}_p{pair[1]:g}"] = time.perf_counter() - t
        say(f"front p{pair[0]:g}+p{pair[1]:g} with energy done")
    pair = st.min_percentiles or (min(st.percentiles), max(st.percentiles))
    if pair[0] == pair[1]:
        pair = (pair[0], min(99.99, pair[0] + 0.9))
    t = time.perf_counter()
    min_front = nsga2_front(data, pair, with_energy=False, population=st.population,
                            generations=st.generations, seed=st.seed)
    timings["nsga2_min"] = time.perf_counter() - t

    scen: dict[str, np.ndarray] = {}
    for j, s in enumerate(data.sites):
        scen[s] = np.eye(J)[j]
    q_opt = float(st.opt_percentile or max(st.percentiles))
    f_opt = fronts.get(q_opt) or nsga2_front(data, (q_opt,), population=st.population,
                                             generations=st.generations, seed=st.seed)
    fronts.setdefault(q_opt, f_opt)
    e_max = float(data.site_energy_kwh.max())
    scen["OPT"] = f_opt.weights[pick_opt(f_opt, st.opt_energy_fraction * e_max)]
    scen["EQ"] = np.full(J, 1.0 / J)
    scen["MIN"] = min_front.weights[pick_min(min_front, data)]
    for name, mix in st.scenarios.items():
        scen[name] = np.array([mix.get(s, 0.0) for s in data.sites])
    qs = sorted({float(q) for q in st.percentiles}
                | {float(q) for p in st.two_percentile for q in p} | set(map(float, pair)))
    rows = scenario_table(data, scen, qs)

    labels = period_labels(prep.ramp_time)
    from skycast.siting.ramps import ramp_ratio

    rr_rows = []
    for name in [n for n in scen if n not in data.sites]:
        q_rr = 99.0
        lab, rr = ramp_ratio(prep.ramps_kw_per_s, scen[name], q_rr, groups=labels)
        _, rr_all = ramp_ratio(prep.ramps_kw_per_s, scen[name], q_rr)
        for g, period in enumerate(lab):
            for j, s in enumerate(data.sites):
                rr_rows.append({"scenario": name, "period": period, "site": s,
                                "percentile": q_rr, "ramp_ratio": rr[g, j]})
        if lab.size > 1:
            for j, s in enumerate(data.sites):
                rr_rows.append({"scenario": name, "period": "all", "site": s,
                                "percentile": q_rr, "ramp_ratio": rr_all[0, j]})
    rr_df = pd.DataFrame(rr_rows)

    pdfs = ramp_pdfs(prep, scen, q=99.0)
    finding = seed_finding(fronts[max(fronts)])

    grid = {}
    if st.grid_check:
        q = float(min(st.percentiles))
        t = time.perf_counter()
        gf, _, _ = grid_front(data, q, steps=st.grid_steps)
        timings[f"grid_p{q:g}"] = time.perf_counter() - t
        diff = compare_fronts(fronts[q], gf)
        back = compare_fronts(gf, fronts[q])
        grid = {"percentile": q, "front": gf, "rel_diff": diff,
                # how much worse the worst NSGA-II member is than a grid allocation with at
                # least its energy, and how much better the best grid member is than every
                # NSGA-II member with at least its energy (both <= 0.01 is the acceptance)
                "nsga_worse_max": float(np.nanmax(diff)),
                "grid_better_max": float(-np.nanmin(back))}
    return StudyResult(cfg, list(data.sites), fronts, fronts_two, min_front, scen, rows, rr_df,
                       pdfs, finding, grid, timings)
