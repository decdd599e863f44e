"""Report section of the forecast stage: skill per horizon against persistence, and time series.

:func:`forecast_report_section` reads ``forecast/<instrument>`` and the evaluation summary of
:func:`skycast.tasks.forecast_eval.evaluate_forecast` and returns ``{"title", "text", "tables",
"figures"}``: pandas DataFrames and matplotlib Figures (object-oriented API) for the report
writer to place (``Report.add_section(**section)``); nothing is written here.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from skycast.report import ReportFigure
from skycast.report.figures import utc_time_axis
from skycast.storage.archive import Archive

__all__ = ["forecast_report_section", "forecast_summary", "metrics_table", "components_table"]


def metrics_table(evaluation: dict, horizons_s=(0, 60, 300, 600, 900)) -> pd.DataFrame:
    """Forecast and persistence errors and correlation at chosen horizons."""
    rows = []
    for r in evaluation["horizons"]:
        if r["horizon_s"] not in horizons_s:
            continue
        rows.append({"horizon [min]": r["horizon_s"] / 60, "n": r["n"],
                     "MAE": r["mae"], "MAE persistence": r["reference_mae"],
                     "RMSE": r["rmse"], "RMSE persistence": r["reference_rmse"],
                     "Pearson": r["pearson"], "Pearson persistence": r["reference_pearson"],
                     "skill": r["skill"]})
    return pd.DataFrame(rows)


def components_table(evaluation: dict, horizons_s=(0, 60, 300, 600, 900)) -> pd.DataFrame | None:
    """RMSE and Pearson correlation of the image forecast, the statistics-only predictor and
    their blend at chosen horizons (None when the evaluation has no components)."""
    comps = evaluation.get("components") or {}
    if not comps:
        return None
    by = {"images": {r["horizon_s"]: r for r in evaluation["horizons"]}}
    by.update({k: {r["horizon_s"]: r for r in v} for k, v in comps.items()})
    rows = []
    for h in horizons_s:
        if h not in by["images"]:
            continue
        row = {"horizon [min]": h / 60, "n": by["images"][h]["n"]}
        for k in ("images", "statistics", "blend"):
            if k in by and h in by[k]:
                row[f"RMSE {k}"] = by[k][h]["rmse"]
        for k in ("images", "statistics", "blend"):
            if k in by and h in by[k]:
                row[f"Pearson {k}"] = by[k][h]["pearson"]
        rows.append(row)
    return pd.DataFrame(rows)


def _series_figure(archive: str, site: str, instrument: str, target: str,
                   horizons_s=(300, 600)) -> Figure | None:
    from skycast.tasks.forecast_eval import forecast_window, observations_for

    arc = Archive(archive, "r")
    fc = forecast_window(arc, site, instrument, None, None)
    if target not in [str(t) for t in fc["target"].values]:
        return None
    obs, have = observations_for(arc, site, fc, "kt")
    if target not in have:
        return None
    fig = Figure(figsize=(9.5, 3.4), dpi=100)
    ax = fig.subplots()
    o = obs.sel(target=target)
    ax.plot(pd.DatetimeIndex(o["time"].values), o.values, color="k", lw=1.0,
            label="measured")
    hs = fc["horizon_s"].values
    for h, c in zip(horizons_s, ("#1f77b4", "#d62728"), strict=False):
        k = int(np.argmin(np.abs(hs - h)))
        valid = pd.DatetimeIndex(fc["issue_time"].values) + pd.Timedelta(seconds=float(hs[k]))
        sub = fc.sel(target=target).isel(horizon=k)
        ax.plot(valid, sub["kt"].values, color=c, lw=1.2, label=f"ray trace {hs[k] / 60:g} min")
        if "kt_persistence" in sub:
            ax.plot(valid, sub["kt_persistence"].values, color=c, lw=0.9, ls="--",
                    label=f"persistence {hs[k] / 60:g} min")
    ax.set(ylabel="clear-sky index kt [-]",
           title=f"{target}: measured and forecast clear-sky index")
    utc_time_axis(ax, o["time"].values, what="valid time")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return fig


def forecast_report_section(archive: str, site: str, instrument: str, evaluation: dict, *,
                            series_target: str | None = None, seconds: float | None = None
                            ) -> dict:
    """Title, text, tables and figures of the forecast stage for the report."""
    from skycast.forecast import compare as cmp

    arc = Archive(archive, "r")
    from skycast.tasks.forecast_inputs import open_product

    fc = open_product(arc, site, f"forecast/{instrument}")
    curves = cmp.curves_frame({instrument: evaluation["horizons"]},
                              {instrument: evaluation.get("clear_fraction") or []})
    figs = [
        ReportFigure(cmp.correlation_figure(curves, title=f"{site}/{instrument}"),
                     name="forecast_correlation.png", caption=(
            "Correlation with the measured clear-sky index kt [-] against the forecast horizon "
            "[min]. Left: the ray-trace forecast (PCC: Pearson correlation coefficient, SCC: "
            "Spearman rank correlation) and persistence (PCC_p: Pearson correlation of the "
            "persistence forecast). Right: the clear fraction of the cloud map along the sun "
            "ray against kt. A forecast helps where its PCC is above PCC_p.")),
        ReportFigure(cmp.skill_figure(curves), name="forecast_skill.png", caption=(
            "Forecast skill against persistence, 1 - RMSE / RMSE_persistence [-], against the "
            "forecast horizon [min]: above 0 the forecast's RMSE is below persistence's.")),
    ]
    tgt = series_target or (evaluation["targets"][0] if evaluation["targets"] else None)
    if tgt is not None:
        f = _series_figure(archive, site, instrument, tgt)
        if f is not None:
            figs.append(ReportFigure(f, name="forecast_series.png", caption=(
                f"Target {tgt}: measured clear-sky index kt [-] (black, 30 s means) and the "
                "forecasts for it at 5 min (blue) and 10 min (red) ahead, plotted at their "
                "valid time (UTC); solid lines the ray trace, dashed the persistence forecast "
                "of the same horizon.")))
    notes = []
    if fc is not None:
        for k in ("camera_source", "height_source", "motion_source"):
            if k in fc.attrs:
                notes.append(f"- {k.split('_')[0]}: {fc.attrs[k]}")
        fl = fc["flags"].values if "flags" in fc else np.zeros(0)
        if "motion_choice" in fc:
            mc = np.bincount(np.asarray(fc["motion_choice"].values, int), minlength=3)
            notes.append(f"- motion advected: pooled at {mc[0]} issues, the slower layer at "
                         f"{mc[1]}, the faster layer at {mc[2]}")
        notes.append(f"- issues {fl.size}: {int(((fl & 1) > 0).sum())} without an image, "
                     f"{int(((fl & 2) > 0).sum())} without motion, "
                     f"{int(((fl & 4) > 0).sum())} with a sun too low to trace")
    text = (f"Ray-trace forecast (seed chapter 6) of `{site}/{instrument}` for "
            f"{', '.join(evaluation['targets'])}: the cloud classes mapped onto the cloud "
            "height (eq. 6.1), advected at 30 s steps to 15 min with the filtered motion or a "
            "resolved layer's, whichever verified best on the issues before, the "
            "sun ray of every target point traced to the advected map (eq. 6.2), the class "
            "fractions weighted by the clear-sky index modes of the last two hours (section "
            "6.4). Verified against the targets' measured clear-sky index (30 s means) with "
            "persistence (section 7.3.4) as the reference; skill = 1 - RMSE / "
            "RMSE_persistence." + (f" Forecast and evaluation took {seconds:.0f} s." if seconds
                                   else ""))
    tables = [metrics_table(evaluation)]
    comp = components_table(evaluation)
    if comp is not None:
        tables.append(comp)
        text += (" The second table sets the image forecast (the ray trace) beside the "
                 "statistics-only predictor it falls back to (persistence relaxed toward the "
                 "two-hour mean by the measured autocorrelation, `kt_statistics`) and their "
                 "blend (`kt_blend`, weights fitted on the forecasts already verified at each "
                 "issue), clear-sky index RMSE and Pearson correlation (eq. 7.2) per horizon.")
    return {"title": "Forecast (chapters 6-7)", "text": text,
            "tables": tables, "figures": figs,
            "notes": "\n".join(notes)}


def forecast_summary(evaluation: dict, *, site: str, instrument: str) -> dict:
    """What the report's headline needs of an evaluation: per horizon the count, RMSE of the
    forecast and of persistence, skill and both correlations (JSON-safe)."""
    keys = ("horizon_s", "n", "rmse", "reference_rmse", "skill", "pearson", "reference_pearson")
    return {"site": site, "instrument": instrument, "targets": list(evaluation["targets"]),
            "horizons": [{k: r.get(k) for k in keys} for r in evaluation["horizons"]]}
