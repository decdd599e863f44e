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

__all__ = ["load_experiment", "comparison_report", "scatter_samples", "clean_json",
           "comparison_tables", "forecast_product"]


def load_experiment(path: str):
    from skycast.forecast.experiment import CompareExperiment
    from skycast.storage.configs import load_config

    return load_config(path, CompareExperiment)


def forecast_product(inst) -> str:
    """The forecast product an instrument of an experiment writes and is verified from:
    ``forecast/<id>``, with ``_truth`` when its camera, classes or height come from the twin's
    truth (:func:`skycast.truth.truth_product_name`)."""
    from skycast.tasks.forecast import product_name
    from skycast.truth import truth_assisted

    return product_name(inst.instrument, truth_assisted(
        camera=inst.camera, classes=inst.classes, height=inst.height))


def comparison_tables(exp, start: str, end: str) -> tuple[dict, object, tuple] | None:
    """The forecast tables (each instrument's :func:`forecast_product`) of every instrument
    issued in ``[start, end]`` (UTC days), the
    observation table of the experiment's variable and targets, and the site's
    ``(latitude, longitude, altitude)``: the inputs of
    :func:`skycast.verify.compare.compare_accumulate`. None where an instrument has no issue
    in the window."""
    from skycast.errors import BadInputError
    from skycast.storage.archive import Archive
    from skycast.tasks.forecast_eval import forecast_window, observations_for

    ref = f"{exp.variable}_{exp.reference}"
    fcs, obs, zsite = {}, None, None
    for inst in exp.instruments:
        arc = Archive(exp.archive_of(inst), "r")
        site = exp.site_of(inst)
        try:
            fc = forecast_window(arc, site, inst.instrument, start, end,
                                 forecast_product(inst))
        except BadInputError:
            return None
        if exp.targets:
            have = [str(t) for t in fc["target"].values]
            gone = [t for t in exp.targets if t not in have]
            if gone:
                raise BadInputError(f"{arc.url}:{site}/forecast/{inst.instrument}",
                                    f"targets {gone} are not forecast (has {have[:6]})")
            fc = fc.sel(target=list(exp.targets))
        fcs[inst.label] = fc[[exp.variable, ref]].load()
        if obs is None:
            obs, have = observations_for(arc, site, fc, exp.variable)
            use = [t for t in (exp.targets or have) if t in have]
            if exp.targets and len(use) != len(exp.targets):
                raise BadInputError(f"{arc.url}:{site}", f"targets "
                                    f"{sorted(set(exp.targets) - set(have))} have no measured "
                                    f"{exp.variable}")
            obs = obs.sel(target=use).load()
            cfg = arc.site_config(site)
            zsite = (cfg.latitude, cfg.longitude, cfg.altitude_m)
    use = [str(t) for t in obs["target"].values]
    return {k: v.sel(target=use) for k, v in fcs.items()}, obs, zsite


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


def comparison_report(exp, results: dict, comparison, out_dir: Path):
    """The report, the CSV tables and the PNG figures of a comparison (returns the Report,
    the curves and table 6.3 in percent). ``comparison`` is the
    :class:`skycast.verify.compare.Comparison` of the experiment's days."""
    from skycast.forecast import compare as cmp
    from skycast.report import Report, ReportFigure, Table

    labels = [i.label for i in exp.instruments]
    curves = cmp.curves_frame({k: results[k]["all"]["horizons"] for k in labels},
                              {k: results[k]["all"].get("clear_fraction") or [] for k in labels})
    clear = {d.isoformat() for d in exp.clear_days}
    frac = comparison.table_6_3.copy()
    frac["day"] = [d + (" (c)" if d in clear else "") for d in frac["day"]]
    t63 = frac.copy()
    for c in t63.columns[1:]:
        t63[c] = 100.0 * t63[c]
    t63.columns = ["day", *[f"{c} [%]" for c in t63.columns[1:]]]
    out_dir.mkdir(parents=True, exist_ok=True)
    curves.to_csv(out_dir / "curves.csv", index=False)
    frac.columns = ["day", *[f"{c} [1]" for c in frac.columns[1:]]]  # fractions, not percent
    frac.to_csv(out_dir / "table_6_3_fractions.csv", index=False)
    comparison.intervals.to_csv(out_dir / "intervals.csv", index=False)
    comparison.curves.to_csv(out_dir / "curves_paired.csv", index=False)
    rows = []
    for k in labels:
        rows.extend({"instrument": k, "window": "all", **r} for r in results[k]["all"]["horizons"])
        for cond, recs in results[k]["all"].get("by_sky_condition", {}).items():
            rows.extend({"instrument": k, "window": f"all/{cond}", **r} for r in recs)
    pd.DataFrame(rows).to_csv(out_dir / "metrics.csv", index=False)
    samples = {k: results[k]["scatter"] for k in labels}
    for k in labels:
        for h, (f, o) in samples[k].items():
            pd.DataFrame({"forecast": f, "measured": o}).to_csv(
                out_dir / f"scatter_{k}_{h}s.csv", index=False)
    truth = exp.truth_assisted
    figs = {"intervals.png": cmp.interval_figure(comparison.intervals, title=(
                f"{exp.id}: {int(100 * exp.confidence)} % block-bootstrap intervals"
                + (f" (truth-assisted: {', '.join(truth)})" if truth else " (blind)"))),
            "correlation.png": cmp.correlation_figure(curves, title=f"{exp.id}: correlation "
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
    iv = comparison.intervals
    st = comparison.settings
    irows = []
    for h in exp.table_horizons_s:
        for metric in ("skill", "pearson"):
            for name in [*labels, *st["pairs"]]:
                r = iv[(iv.horizon_s == h) & (iv.metric == metric) & (iv.forecast == name)]
                if len(r):
                    r = r.iloc[0]
                    irows.append({"horizon [min]": h / 60, "metric": metric, "forecast": name,
                                  "estimate": r["estimate"], "lo": r["lo"], "hi": r["hi"],
                                  "n": r["n"], "blocks": r["n_blocks"]})
    rep.add_section("Skill and correlation with intervals", text=(
        f"Paired samples (an issue, horizon and target counts only where the measurement, "
        f"persistence and every instrument's forecast exist), {int(100 * st['confidence'])} % "
        f"percentile intervals of a block bootstrap: {st['n_blocks']} blocks of "
        f"{st['block_s'] / 3600:g} h of issue time drawn with replacement, "
        f"{st['n_resamples']} resamples, seed {st['seed']}, the same draw for every horizon "
        "and instrument (so the interval of a difference is paired). Every horizon is in "
        "`intervals.csv`."), tables=Table(irows),
        figures=[ReportFigure(figs["intervals.png"], name="intervals.png")])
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
        "days, of the sky-imager forecast (SI) and persistence (P), over the paired samples, "
        "as table 6.3 (fractions in `table_6_3_fractions.csv`)."), tables=Table(t63))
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

