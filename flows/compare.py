"""``skycast compare EXPERIMENT.yaml``: forecasts of two or more instruments over days, their
verification, and the report (seed chapter 7).

:func:`run_comparison` reads the experiment (:class:`skycast.forecast.experiment.CompareExperiment`),
runs the stages it asks for where their product is missing (detection, motion; each
instrument through the geometry its ``camera`` names: ``calibration``, ``nominal`` or, only when
named, the twin's ``truth``), makes each instrument's forecast over the window
(:func:`skycast.flows.forecast.run_forecast`, a Prefect flow on Dask or in this process),
compares the instruments day by day with the pure comparison
(:mod:`skycast.verify.compare`: paired samples, per-hour blocks, bootstrap intervals, table
6.3), verifies each instrument over all days (:func:`skycast.tasks.forecast_eval.evaluate_forecast`:
the stored verification product, Spearman, dispersion, sky conditions) and writes tables,
figures and the self-contained HTML report (:func:`skycast.tasks.compare.comparison_report`)
to ``out_dir``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from skycast.errors import BadInputError
from skycast.tasks.compare import (
    clean_json,
    comparison_report,
    comparison_tables,
    forecast_product,
    load_experiment,
    scatter_samples,
)

__all__ = ["run_comparison", "forecast_instrument", "prepare_instrument", "compare_state",
           "compare_days", "merge_comparisons"]


def prepare_instrument(exp, inst, engine: str = "local", dask_address: str | None = None) -> dict:
    """Run the stages ``exp.prepare`` names where the instrument's product is missing."""
    from skycast.storage.archive import Archive
    from skycast.tasks.forecast_inputs import class_product, open_product
    from skycast.tasks.motion import product_name as motion_product

    arc_url, site = exp.archive_of(inst), exp.site_of(inst)
    done: dict = {}
    start, end = exp.start.isoformat(), exp.end.isoformat()
    arc = Archive(arc_url, "r")
    # cloud_class/<id>, or its _truth form where a calibration seeded from truth made it
    if "detect" in exp.prepare and inst.classes == "product" and open_product(
            arc, site, class_product(arc, site, inst.instrument, truth=True)) is None:
        from skycast.flows.detect import run_detect, run_detect_local

        # the class product is blind: a truth-camera run detects through the instrument's own
        # geometry (auto: its calibration, else its nominal camera) and uses the true camera
        # in motion and forecast only
        det_camera = "auto" if inst.camera == "truth" else inst.camera
        if engine == "local":
            done["detect"] = run_detect_local(arc_url, site, inst.instrument, start, end,
                                              method=inst.detect_method, camera=det_camera)
        else:
            done["detect"] = run_detect(arc_url, site, inst.instrument, start, end,
                                        method=inst.detect_method, dask_address=dask_address,
                                        camera=det_camera)
    if "motion" in exp.prepare and open_product(Archive(arc_url, "r"), site, motion_product(
            inst.instrument, inst.camera)) is None:
        camera = inst.camera  # each instrument through its own geometry; truth only when named
        if engine == "local":
            from skycast.motion.interface import DEFAULT_METHOD
            from skycast.tasks.motion import (
                block_heights,
                estimate_block,
                finish_motion,
                heights_source,
                plan_motion,
            )

            arc = Archive(arc_url, "r")
            last = f"{end}T23:59:59Z"  # the experiment's days only (not a calibration day)
            blocks = plan_motion(arc_url, site, inst.instrument, start, last, block_size=60)
            hs = block_heights(arc, site, blocks, None)
            recs = [r for b, (h, _) in zip(blocks, hs, strict=True)
                    for r in estimate_block(arc_url, site, inst.instrument, b,
                                            method=DEFAULT_METHOD, height_m=h, camera=camera)]
            done["motion"] = finish_motion(arc_url, site, inst.instrument, recs,
                                           method=DEFAULT_METHOD, height_m=hs[0][0],
                                           height_source=heights_source(hs), camera=camera)
        else:
            from skycast.flows.motion import run_motion

            done["motion"] = run_motion(arc_url, site, inst.instrument, start=start,
                                        end=f"{end}T23:59:59Z", camera=camera,
                                        dask_address=dask_address)
    return done


def forecast_instrument(exp, inst, *, engine: str = "local",
                        dask_address: str | None = None) -> dict:
    """One instrument's forecast over the experiment's window (what :func:`run_comparison`
    makes before verifying; instruments can be forecast in separate processes with this and
    compared afterwards with ``run_forecast: false``)."""
    from skycast.flows.forecast import run_forecast
    from skycast.forecast.raytrace import horizons_grid

    hz = horizons_grid(exp.max_horizon_s, exp.step_s).tolist()
    h = inst.height
    if isinstance(h, str) and h not in ("auto", "product", "ceilometer"):
        h = float(h)
    return run_forecast(exp.archive_of(inst), exp.site_of(inst), inst.instrument, exp.domain,
                        start=exp.start.isoformat(), end=f"{exp.end.isoformat()}T23:59:59Z",
                        issue_every_s=exp.issue_every_s, engine=engine,
                        dask_address=dask_address, method=inst.method, classes=inst.classes,
                        camera=inst.camera, height=h, horizons_s=hz,
                        method_options=dict(inst.method_options) or None)


def compare_state(exp) -> tuple:
    """The comparison state (:mod:`skycast.verify.compare`) of an experiment's stored
    forecasts, accumulated day by day; returns ``(state, {day: counts or reason})``."""
    from skycast.verify.compare import compare_accumulate, compare_init

    state = compare_init([i.label for i in exp.instruments], block_s=exp.block_s)
    counts: dict = {}
    for d in exp.days:
        tables = comparison_tables(exp, d, d)
        if tables is None:
            counts[d] = "no issue of every instrument on this day"
            continue
        fcs, obs, zsite = tables
        counts[d] = compare_accumulate(state, fcs, obs, variable=exp.variable,
                                       reference=f"{exp.variable}_{exp.reference}",
                                       zenith_site=zsite,
                                       observed_average_s=exp.observed_average_s)
    if not state.sums:
        raise BadInputError(exp.id, f"no paired samples of {[i.label for i in exp.instruments]}"
                            f" on {exp.days[0]}..{exp.days[-1]} (forecast first)")
    return state, counts


def compare_days(exp) -> tuple:
    """:func:`compare_state` and :func:`skycast.verify.compare.compare_compute`; returns
    ``(Comparison, {day: counts or reason})``."""
    from skycast.verify.compare import compare_compute

    state, counts = compare_state(exp)
    return compare_compute(state, table_horizons_s=exp.table_horizons_s,
                           n_resamples=exp.bootstrap_resamples, confidence=exp.confidence,
                           seed=exp.bootstrap_seed), counts


def merge_comparisons(experiments: list, out_dir: str) -> dict:
    """Compare the stored forecasts of several experiments (e.g. the days of one comparison
    processed in separate archives) as one: their states merged
    (:func:`skycast.verify.compare.compare_merge`), the intervals computed once. The
    experiments must have the same instrument labels, block length and bootstrap settings.
    Writes ``intervals.csv``, ``curves_paired.csv``, ``table_6_3_fractions.csv``,
    ``intervals.png`` and ``summary.json`` to ``out_dir``; returns the summary."""
    from skycast.forecast.compare import interval_figure
    from skycast.verify.compare import compare_compute, compare_merge

    exps = [load_experiment(e) if isinstance(e, str | Path) else e for e in experiments]
    first = exps[0]
    keys = ("block_s", "bootstrap_resamples", "confidence", "bootstrap_seed",
            "table_horizons_s", "variable", "reference")
    for e in exps[1:]:
        diff = [k for k in keys if getattr(e, k) != getattr(first, k)]
        if diff or [i.label for i in e.instruments] != [i.label for i in first.instruments]:
            raise BadInputError(e.id, f"differs from {first.id} in {diff or ['instruments']}")
    seen: dict = {}
    for e in exps:  # a day counted twice would be double counting
        for d in e.days:
            if d in seen:
                raise BadInputError(e.id, f"day {d} is also in {seen[d]}: each day once")
            seen[d] = e.id
    state, counts = None, {}
    for e in exps:
        st, c = compare_state(e)
        counts[e.id] = c
        state = st if state is None else compare_merge(state, st)
    cmp = compare_compute(state, table_horizons_s=first.table_horizons_s,
                          n_resamples=first.bootstrap_resamples, confidence=first.confidence,
                          seed=first.bootstrap_seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cmp.intervals.to_csv(out / "intervals.csv", index=False)
    cmp.curves.to_csv(out / "curves_paired.csv", index=False)
    t63 = cmp.table_6_3.copy()
    t63.columns = ["day", *[f"{c} [1]" for c in t63.columns[1:]]]
    t63.to_csv(out / "table_6_3_fractions.csv", index=False)
    truth = sorted({t for e in exps for t in e.truth_assisted})
    fig = interval_figure(cmp.intervals, title=(
        f"{' + '.join(e.id for e in exps)}: {int(100 * first.confidence)} % block-bootstrap "
        "intervals" + (f" (truth-assisted: {', '.join(truth)})" if truth else " (blind)")))
    fig.savefig(out / "intervals.png")
    summary = {"experiment": " + ".join(e.id for e in exps), "out": str(out),
               "truth_assisted": truth, "intervals": cmp.settings, "days": counts,
               "intervals_at_table_horizons": json.loads(cmp.intervals[
                   cmp.intervals.horizon_s.isin(first.table_horizons_s)].to_json(
                   orient="records"))}
    (out / "summary.json").write_text(json.dumps(clean_json(summary), indent=1))
    return summary


def run_comparison(experiment: str, out_dir: str, *, engine: str = "local",
                   dask_address: str | None = None) -> dict:
    """Run a comparison (module docstring); returns a JSON-safe summary."""
    from skycast.tasks.forecast_eval import evaluate_forecast
    from skycast.tasks.report import write_report

    t0 = time.perf_counter()
    exp = load_experiment(experiment) if isinstance(experiment, str | Path) else experiment
    out = Path(out_dir)
    start, end = exp.start.isoformat(), exp.end.isoformat()
    results: dict = {}
    for inst in exp.instruments:
        arc, site = exp.archive_of(inst), exp.site_of(inst)
        r: dict = {"prepared": prepare_instrument(exp, inst, engine, dask_address)}
        if exp.run_forecast:
            r["forecast"] = forecast_instrument(exp, inst, engine=engine,
                                                dask_address=dask_address)
        ev = {"variable": exp.variable, "reference": exp.reference,
              "targets": list(exp.targets) if exp.targets else None,
              "observed_average_s": exp.observed_average_s}
        ev["product"] = forecast_product(inst)  # forecast/<id>, or <id>_truth
        r["all"] = evaluate_forecast(arc, site, inst.instrument, start, end, **ev)
        r["scatter"] = scatter_samples(arc, site, inst.instrument, start, end, exp.targets,
                                       exp.variable, exp.scatter_horizons_s,
                                       exp.observed_average_s, product=ev["product"])
        results[inst.label] = r
    comparison, day_counts = compare_days(exp)
    rep, curves, t63 = comparison_report(exp, results, comparison, out)
    files = write_report(rep, str(out), name="report")
    summary = {"experiment": exp.id, "out": str(out), "report": files["html"],
               "csv": sorted(str(p) for p in out.glob("*.csv")),
               "png": sorted(str(p) for p in out.glob("*.png")),
               "truth_assisted": exp.truth_assisted,
               "table_6_3": json.loads(t63.to_json(orient="records")),
               "intervals": comparison.settings,
               "intervals_at_table_horizons": json.loads(comparison.intervals[
                   comparison.intervals.horizon_s.isin(exp.table_horizons_s)].to_json(
                   orient="records")),
               "days": day_counts,
               "instruments": {k: {"horizons": v["all"]["horizons"],
                                   "clear_fraction": v["all"].get("clear_fraction"),
                                   "skipped_days": v.get("skipped_days", {}),
                                   "truth_assisted": v["all"].get("truth_assisted") or [],
                                   "forecast": {kk: vv for kk, vv in v.get("forecast", {}).items()
                                                if kk != "notes"}}
                               for k, v in results.items()},
               "seconds": round(time.perf_counter() - t0, 1)}
    (out / "summary.json").write_text(json.dumps(clean_json(summary), indent=1))
    return summary


