"""Instrument comparison tables and figures (seed table 6.3, figures 7.4-7.6 and 7.8).

Pure functions: verification records in (the per-horizon mappings of
:func:`skycast.verify.accumulate.records`), pandas DataFrames and matplotlib Figures out
(object-oriented API, no pyplot, no global state). The orchestration is
``skycast.tasks.compare``.

- :func:`table_6_3`: mean absolute error per day and for all days, as a percentage of the mean
  measured value, of the sky-imager forecast (SI) and persistence (P) at chosen horizons (the
  layout of table 6.3; the table itself is the one place where percent is used, as in the seed;
  the CSV beside it holds fractions);
- :func:`curves_frame`: Pearson, Spearman, MAD / RMSD about the 1:1 line, MAE, RMSE and skill
  against horizon for every instrument and its persistence (figures 7.4, 7.5, 7.8);
- :func:`interval_figure`: skill and correlation against horizon with their block-bootstrap
  intervals for each instrument and for the difference (:mod:`skycast.verify.compare`);
- :func:`correlation_figure`, :func:`dispersion_figure`, :func:`scatter_figure`: figures 7.4/7.8
  (a, c: forecast vs measured kt with persistence dashed; b, d: clear fraction vs measured kt),
  7.5 and 7.6 (measured vs forecast clear-sky index at the nowcast and at 10 min).

References
----------
Urquhart, B. (2014), table 6.3, section 7.4, figures 7.4-7.6 and 7.8.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["table_6_3", "curves_frame", "correlation_figure", "dispersion_figure",
           "scatter_figure", "skill_figure", "interval_figure"]


def _by_h(records: Sequence[Mapping]) -> dict[int, Mapping]:
    return {int(r["horizon_s"]): r for r in records}


def table_6_3(per_day: Mapping[str, Mapping[str, Sequence[Mapping]]],
              totals: Mapping[str, Sequence[Mapping]], horizons_s: Sequence[int], *,
              clear_days: Sequence[str] = ()) -> pd.DataFrame:
    """Table 6.3: per day and all days, nMAE [%] of the forecast (SI) and persistence (P).

    Parameters
    ----------
    per_day : mapping day -> instrument -> records
    totals : mapping instrument -> records (all days)
    horizons_s : horizons [s] of the columns (300, 600, 900 in the seed)
    clear_days : days marked ``c`` (clear), as the seed's superscript

    Returns
    -------
    DataFrame: one row per day and a last row "all days"; columns
    ``<instrument> SI <h> min [%]`` and ``<instrument> P <h> min [%]``.
    """
    rows = []
    for day in sorted(per_day) + ["all days"]:
        src = totals if day == "all days" else per_day[day]
        label = day + (" (c)" if day in clear_days else "")
        row: dict = {"day": label}
        for inst, recs in src.items():
            by = _by_h(recs)
            for h in horizons_s:
                r = by.get(int(h), {})
                m = int(h) // 60
                row[f"{inst} SI {m} min [%]"] = 100.0 * float(r.get("nmae", np.nan))
                row[f"{inst} P {m} min [%]"] = 100.0 * float(r.get("reference_nmae", np.nan))
        rows.append(row)
    return pd.DataFrame(rows)


_CURVE_KEYS = ("n", "pearson", "spearman", "mad_1to1", "rmsd_1to1", "mae", "rmse", "nmae",
               "nrmse", "mbe", "skill")


def curves_frame(results: Mapping[str, Sequence[Mapping]],
                 clear_fraction: Mapping[str, Sequence[Mapping]] | None = None
                 ) -> pd.DataFrame:
    """Long table: one row per (instrument, forecast) and horizon, forecast in
    ``{"sky imager", "persistence"}`` (persistence from the ``reference_*`` metrics)."""
    rows = []
    for inst, recs in results.items():
        cf = _by_h(clear_fraction.get(inst) or []) if clear_fraction else {}
        for r in recs:
            h = int(r["horizon_s"])
            base = {"instrument": inst, "horizon_s": h, "horizon_min": h / 60.0}
            si = {k: r.get(k, np.nan) for k in _CURVE_KEYS}
            c = cf.get(h, {})
            si.update({"clear_fraction_pearson": c.get("pearson", np.nan),
                       "clear_fraction_spearman": c.get("spearman", np.nan),
                       "clear_fraction_rmsd_p5p95": c.get("rmsd_p5p95", np.nan)})
            rows.append({**base, "forecast": "sky imager", **si})
            pr = {k: r.get(f"reference_{k}", np.nan) for k in _CURVE_KEYS if k != "skill"}
            pr["n"] = r.get("n", np.nan)
            rows.append({**base, "forecast": "persistence", **pr})
    return pd.DataFrame(rows)


_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


def correlation_figure(curves: pd.DataFrame, *, title: str = "") -> Figure:
    """Figures 7.4 / 7.8: PCC and SCC vs horizon, forecast (solid) and persistence (dashed);
    right panel: clear fraction vs measured kt."""
    fig = Figure(figsize=(10.5, 4.0), dpi=100)
    ax, bx = fig.subplots(1, 2)
    for k, inst in enumerate(curves["instrument"].unique()):
        c = _COLORS[k % len(_COLORS)]
        si = curves[(curves.instrument == inst) & (curves.forecast == "sky imager")]
        pe = curves[(curves.instrument == inst) & (curves.forecast == "persistence")]
        ax.plot(si.horizon_min, si.pearson, "-", color=c, label=f"{inst} PCC")
        ax.plot(si.horizon_min, si.spearman, "-.", color=c, label=f"{inst} SCC", alpha=0.7)
        ax.plot(pe.horizon_min, pe.pearson, "--", color=c, label=f"{inst} PCC$_p$", alpha=0.8)
        if "clear_fraction_pearson" in si:
            bx.plot(si.horizon_min, si.clear_fraction_pearson, "-", color=c,
                    label=f"{inst} PCC")
            bx.plot(si.horizon_min, si.clear_fraction_spearman, "-.", color=c,
                    label=f"{inst} SCC", alpha=0.7)
    ax.set(xlabel="forecast horizon [min]", ylabel="correlation [-]",
           title="forecast vs measured clear-sky index")
    bx.set(xlabel="forecast horizon [min]", ylabel="correlation [-]",
           title="clear fraction vs measured clear-sky index")
    for a in (ax, bx):
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def dispersion_figure(curves: pd.DataFrame, *, title: str = "") -> Figure:
    """Figure 7.5 (a, c): Euclidean dispersion (RMSD about the 1:1 line) vs horizon."""
    fig = Figure(figsize=(6.0, 4.0), dpi=100)
    ax = fig.subplots()
    for k, inst in enumerate(curves["instrument"].unique()):
        c = _COLORS[k % len(_COLORS)]
        si = curves[(curves.instrument == inst) & (curves.forecast == "sky imager")]
        pe = curves[(curves.instrument == inst) & (curves.forecast == "persistence")]
        ax.plot(si.horizon_min, si.rmsd_1to1, "-", color=c, label=f"{inst} RMSD")
        ax.plot(pe.horizon_min, pe.rmsd_1to1, "--", color=c, label=f"{inst} RMSD$_p$")
    ax.set(xlabel="forecast horizon [min]", ylabel="RMSD about 1:1 [-]",
           title=title or "Euclidean dispersion of the clear-sky index")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def skill_figure(curves: pd.DataFrame, *, title: str = "") -> Figure:
    """Skill ``1 - RMSE / RMSE_persistence`` vs horizon per instrument."""
    fig = Figure(figsize=(6.0, 3.6), dpi=100)
    ax = fig.subplots()
    for k, inst in enumerate(curves["instrument"].unique()):
        si = curves[(curves.instrument == inst) & (curves.forecast == "sky imager")]
        ax.plot(si.horizon_min, si.skill, "-o", ms=3, color=_COLORS[k % len(_COLORS)],
                label=inst)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set(xlabel="forecast horizon [min]", ylabel="skill vs persistence [-]",
           title=title or "skill against persistence")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def scatter_figure(samples: Mapping[str, Mapping[int, tuple[np.ndarray, np.ndarray]]], *,
                   title: str = "", max_points: int = 20000, seed: int = 0) -> Figure:
    """Figure 7.6: measured vs forecast clear-sky index, one row per instrument, one column
    per horizon (``samples[instrument][horizon_s] = (forecast, measured)``)."""
    insts = list(samples)
    hs = sorted({h for s in samples.values() for h in s})
    fig = Figure(figsize=(3.3 * max(1, len(hs)), 3.2 * max(1, len(insts))), dpi=100)
    axes = np.atleast_2d(fig.subplots(max(1, len(insts)), max(1, len(hs)), squeeze=False))
    rng = np.random.default_rng(seed)
    for i, inst in enumerate(insts):
        for j, h in enumerate(hs):
            ax = axes[i, j]
            f, o = samples[inst].get(h, (np.zeros(0), np.zeros(0)))
            ok = np.isfinite(f) & np.isfinite(o)
            f, o = f[ok], o[ok]
            if f.size > max_points:
                k = rng.choice(f.size, max_points, replace=False)
                f, o = f[k], o[k]
            ax.scatter(o, f, s=2, alpha=0.25, color=_COLORS[i % len(_COLORS)],
                       rasterized=True)
            ax.plot([0, 1.6], [0, 1.6], "k-", lw=0.8)
            ax.set(xlim=(0, 1.6), ylim=(0, 1.6), xlabel="measured kt [-]",
                   ylabel="forecast kt [-]",
                   title=f"{inst}, {'nowcast' if h == 0 else f'{h / 60:g} min'}")
            ax.set_aspect("equal")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def interval_figure(intervals: pd.DataFrame, *, title: str = "",
                    reference: str = "persistence") -> Figure:
    """Skill (left) and Pearson correlation (right) against horizon, each instrument (top) and
    each difference ``A - B`` (bottom), with the bootstrap interval shaded (the
    ``intervals`` table of :class:`skycast.verify.compare.Comparison`)."""
    fig = Figure(figsize=(10.5, 7.0), dpi=100)
    axes = fig.subplots(2, 2, sharex=True)
    names = [n for n in intervals["forecast"].unique() if " - " not in n]
    diffs = [n for n in intervals["forecast"].unique() if " - " in n]
    for col, metric in enumerate(("skill", "pearson")):
        for row, group in enumerate((names, diffs)):
            ax = axes[row, col]
            for k, name in enumerate(group):
                d = intervals[(intervals.forecast == name) & (intervals.metric == metric)]
                if d.empty:
                    continue
                d = d.sort_values("horizon_s")
                x = d.horizon_s / 60.0
                c = "0.4" if name == reference else _COLORS[k % len(_COLORS)]
                ax.plot(x, d.estimate, "--" if name == reference else "-o", ms=3, color=c,
                        label=name)
                ax.fill_between(x, d.lo, d.hi, color=c, alpha=0.2, lw=0)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            what = "skill vs persistence" if metric == "skill" else "Pearson correlation"
            ax.set(ylabel=f"{what}{' difference' if row else ''} [-]",
                   xlabel="forecast horizon [min]" if row else "")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
