"""The outputs of ``skycast compare EXPERIMENT.yaml``: tables like table 6.3, curves like
figures 7.4 / 7.8, scatter like figure 7.6, as CSV, PNG and one self-contained HTML report.

:func:`comparison_report` turns the per-instrument verification results collected by
``skycast.flows.compare.run_comparison`` into the report, CSV files and PNG figures
(:mod:`skycast.forecast.compare` builds the tables and figures); :func:`scatter_samples` reads
the (forecast, measured) pairs of the scatter horizons from an archived forecast. No science is
decided here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from skycast.jsonable import clean_json

__all__ = ["load_experiment", "comparison_report", "scatter_samples", "clean_json"]


def load_experiment(path: str):
    from skycast.forecast.experiment import CompareExperiment
    from skycast.storage.configs import load_config

    return load_config(path, CompareExperiment)


def scatter_samples(archive: str, site: str, instrument: str, start: str, end: str,
                    targets, variable: str, horizons_s, observed_average_s, *,
                    product: str | None = None) -> dict:
    """``{horizon_s: (forecast, measured)}`` sample arrays of the chosen horizons
    (``product``: the forecast product, default ``forecast/<instrument>``)."""
    from skycast.storage.archive import Archive
    from skycast.tasks.forecast_eval import forecast_window, observations_for
    from skycast.verify.cube import chunk_samples

    arc = Archive(archive, "r")
    fc = forecast_window(arc, site, instrument, start, end, product)
    hs = np.asarray(fc["horizon_s"].values, float)
    keep = [int(np.argmin(np.abs(hs - h))) for h in horizons_s]
    obs, have = observations_for(arc, site, fc, variable)
    use = [t for t in (targets or have) if t in have]
    sub = fc[[variable]].isel(horizon=keep).sel(target=use).load()
    cols, _ = chunk_samples(sub, obs.sel(target=use).load(), variable=variable,
                            observed_average_s=observed_average_s)
    out = {}
    for h in horizons_s:
        sel = cols["horizon_s"] == int(h)
        out[int(h)] = (cols["forecast"][sel].astype(float), cols["observed"][sel].astype(float))
    return out


def comparison_report(exp, results: dict, out_dir: Path):
    """The report, the CSV tables and the PNG figures of a comparison (returns the Report)."""
    from skycast.forecast import compare as cmp
    from skycast.report import Report, ReportFigure, Table

    labels = [i.label for i in exp.instruments]
    curves = cmp.curves_frame({k: results[k]["all"]["horizons"] for k in labels},
                              {k: results[k]["all"].get("clear_fraction") or [] for k in labels})
    per_day = {d: {k: results[k]["days"][d]["horizons"] for k in labels
                   if d in results[k]["days"]} for d in exp.days}
    per_day = {d: v for d, v in per_day.items() if v}
    t63 = cmp.table_6_3(per_day, {k: results[k]["all"]["horizons"] for k in labels},
                        exp.table_horizons_s, clear_days=[d.isoformat() for d in exp.clear_days])
    out_dir.mkdir(parents=True, exist_ok=True)
    curves.to_csv(out_dir / "curves.csv", index=False)
    frac = (t63.set_index("day") / 100.0).reset_index()
    frac.columns = [c.replace(" [%]", " [1]") for c in frac.columns]  # fractions, not percent
    frac.to_csv(out_dir / "table_6_3_fractions.csv", index=False)
    rows = []
    for k in labels:
        for part, recs in (("all", results[k]["all"]["horizons"]),
                           *[(d, results[k]["days"][d]["horizons"]) for d in
                             sorted(results[k]["days"])]):
            rows.extend({"instrument": k, "window": part, **r} for r in recs)
        for cond, recs in results[k]["all"].get("by_sky_condition", {}).items():
            rows.extend({"instrument": k, "window": f"all/{cond}", **r} for r in recs)
    pd.DataFrame(rows).to_csv(out_dir / "metrics.csv", index=False)
    samples = {k: results[k]["scatter"] for k in labels}
    for k in labels:
        for h, (f, o) in samples[k].items():
            pd.DataFrame({"forecast": f, "measured": o}).to_csv(
                out_dir / f"scatter_{k}_{h}s.csv", index=False)
    figs = {"correlation.png": cmp.correlation_figure(curves, title=f"{exp.id}: correlation "
                                                       "(figures 7.4, 7.8)"),
            "dispersion.png": cmp.dispersion_figure(curves),
            "skill.png": cmp.skill_figure(curves),
            "scatter.png": cmp.scatter_figure(samples, title="measured vs forecast clear-sky "
                                              "index (figure 7.6)")}
    for name, fig in figs.items():
        fig.savefig(out_dir / name)
    rep = Report(f"Instrument comparison {exp.id}",
                 intro=(exp.description or "") + f"\n\nDays {exp.start} to {exp.end}; "
                 f"compared: the {exp.variable} of {', '.join(exp.targets or ['every measured target'])}; "
                 f"reference: {exp.reference}.")
    assisted = {k: results[k]["all"].get("truth_assisted") or [] for k in labels}
    if any(assisted.values()):
        from skycast.truth import truth_sentence

        rep.add_section("Inputs from the twin's truth (TRUTH-ASSISTED)", text="\n\n".join(
            f"{k}: truth_assisted: {a}. {truth_sentence(a)}" if a else
            f"{k}: blind (nothing from the twin's truth)" for k, a in assisted.items()))
    summary = []
    for k in labels:
        by = {r["horizon_s"]: r for r in results[k]["all"]["horizons"]}
        for h in (0, 300, 600, 900):
            if h in by:
                summary.append({"instrument": k, "horizon [min]": h / 60, "n": by[h]["n"],
                                "PCC": by[h]["pearson"], "PCC persistence":
                                by[h]["reference_pearson"], "nMAE": by[h]["nmae"],
                                "nMAE persistence": by[h]["reference_nmae"],
                                "skill": by[h]["skill"]})
    rep.add_section("Per horizon (all days)", text=(
        "Pearson correlation (eq. 7.2), normalised MAE (section 6.5.2.1; a fraction of the "
        "mean measured value) and skill 1 - RMSE / RMSE_persistence of the forecast and of "
        "persistence (section 7.3.4). Every horizon is in `curves.csv`."),
        tables=Table(summary), figures=[ReportFigure(figs["correlation.png"],
                                                     caption="figures 7.4 / 7.8",
                                                     name="correlation.png"),
                                        ReportFigure(figs["skill.png"], name="skill.png")])
    rep.add_section("Table 6.3: MAE per day", text=(
        "Mean absolute error as a percentage of the mean measured value, per day and for all "
        "days, of the sky-imager forecast (SI) and persistence (P), as table 6.3 (fractions in "
        "`table_6_3_fractions.csv`)."), tables=Table(t63))
    rep.add_section("Dispersion and scatter", figures=[
        ReportFigure(figs["dispersion.png"], caption="figure 7.5 (a, c)", name="dispersion.png"),
        ReportFigure(figs["scatter.png"], caption="figure 7.6", name="scatter.png")])
    notes = []
    for k in labels:
        fl = results[k].get("forecast", {}).get("issues_flagged")
        if fl:
            notes.append(f"- {k}: issues flagged {fl}; notes {results[k]['forecast'].get('notes')}")
    if notes:
        rep.add_section("How the forecasts were made", text="\n".join(notes))
    return rep, curves, t63

