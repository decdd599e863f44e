"""The demo report's sections, one function each, in page order in :data:`DEMO_SECTIONS`.

Each takes the :class:`~skycast.report.Report` being built and the
:class:`~skycast.tasks.demo_context.DemoContext`, and adds its section. A stage adds its section
with one function appended to :data:`DEMO_SECTIONS`::

    def detection_section(rep: Report, ctx: DemoContext) -> None:
        res = ctx.stages.get("detect/usi1")
        rep.add_section("Cloud detection (chapter 4)", tables=[res],
                        text="Cloud fraction per camera against the twin's true classes.")

    DEMO_SECTIONS.append(detection_section)

:mod:`skycast.tasks.demo_report` builds the report from them and re-exports these names.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from skycast.report import Report, ReportFigure, Table, image_png, time_series_figure
from skycast.report.content import slugify
from skycast.tasks.demo_context import (
    DemoContext,
    _no_real_text,
    _origin,
    _real_and_twin,
    _real_ids,
)
from skycast.tasks.demo_tables import (
    _content_section,
    _fmt,
    _plain_name,
    _rows_text,
    _scalars,
    _time_or_text,
)

__all__ = ["DEMO_SECTIONS", "SERIES_VARIABLES", "headline_section", "stages_section",
           "calibration_section", "archive_section", "quarantine_section", "previews_section",
           "series_section", "detect_section"]

SERIES_VARIABLES = ("ghi", "power", "current", "opaque_cloud_percent")
"""Variable plotted for a sensor network: the first of these it has, else its first variable."""

_MAX_RESULT_ROWS = 12  # per stage in the results table


def headline_section(rep: Report, ctx: DemoContext) -> None:
    """At a glance: what ran on what data, and the forecast's skill and correlation against
    persistence per horizon, in plain sentences where the correlation is not positive."""
    real, twin = _real_and_twin(ctx)
    paras = []
    if "twin" in ctx.stages:
        t_rows = [r for r in twin if r["kind"] == "images"]
        span = ""
        if t_rows:
            span = f" from {t_rows[0]['start']} to {t_rows[0]['end']} UTC"
        paras.append("Data: A synthetic twin day" + span + ": " + (_rows_text(twin) or
                     "nothing stored") + ". Its ground truth is used only where a section says "
                     "it evaluates against truth.")
    else:
        paras.append("Data: No twin in this run (`--no-twin`).")
    if real:
        paras.append("Real recorded data found and ingested: " + _rows_text(real) + ".")
    else:
        paras.append("No real recorded data was found (no `--data` folder, and no "
                     "`../shared/data` beside the working folder): the sections on real data "
                     "below are empty or skipped.")
    summ = ctx.sections.get("headline/forecast")
    tables = None
    if summ:
        rows = [r for r in summ["horizons"] if r["horizon_s"] in (60, 300, 600, 900)]
        tables = Table([{"horizon": r["horizon_s"] / 60, "n": r["n"], "rmse": r["rmse"],
                         "ref_rmse": r["reference_rmse"], "skill": r["skill"],
                         "pcc": r["pearson"], "pcc_p": r["reference_pearson"]} for r in rows],
                       columns={"horizon": "horizon", "n": "forecasts", "rmse": "RMSE",
                                "ref_rmse": "RMSE persistence", "skill": "skill",
                                "pcc": "correlation", "pcc_p": "correlation persistence"},
                       units={"horizon": "min", "rmse": "kt", "ref_rmse": "kt"},
                       formats={"horizon": "g", "rmse": ".3f", "ref_rmse": ".3f",
                                "skill": "+.2f", "pcc": "+.2f", "pcc_p": "+.2f"},
                       caption="Forecast of the clear-sky index kt against persistence "
                               "(skill = 1 - RMSE / RMSE persistence; correlation: Pearson, "
                               "with the measured kt)")
        paras.append(f"Forecast: The ray-trace forecast (seed chapter 6) of "
                     f"`{summ['site']}/{summ['instrument']}` for {len(summ['targets'])} "
                     "targets, verified against their measured clear-sky index with "
                     "persistence as the reference (seed section 7.3.4).")
        bad = [r for r in rows if r["pearson"] is not None and np.isfinite(r["pearson"])
               and r["pearson"] <= 0]
        if bad:
            hs = " and ".join(f"{r['horizon_s'] / 60:g}" for r in bad)
            cs = " and ".join(_fmt(r["pearson"], "+.2f") for r in bad)
            paras.append(f"At {hs} min the forecast's correlation with the measurement is "
                         f"{cs}, not positive: there the forecast does not say when the "
                         "irradiance rises or falls, and a positive skill comes only from an "
                         "error smaller than persistence's around the mean.")
        worse = [r for r in rows if r["pearson"] is not None and r["reference_pearson"]
                 is not None and np.isfinite(r["pearson"]) and r["pearson"] > 0
                 and r["pearson"] < r["reference_pearson"]]
        if worse:
            paras.append("At " + " and ".join(f"{r['horizon_s'] / 60:g}" for r in worse)
                         + " min the forecast correlates less with the measurement than "
                         "persistence does.")
    else:
        reason = (ctx.stages.get("forecast") or {}).get("skipped", "the stage did not run")
        paras.append(f"Forecast: None in this run: {reason}.")
    rep.add_section("At a glance", text="\n\n".join(paras), tables=tables)


def stages_section(rep: Report, ctx: DemoContext) -> None:
    """What each stage did and how long it took: a status table and a results table."""
    rows, results = [], []
    for name, res in ctx.stages.items():
        res = res if isinstance(res, dict) else {"result": res}
        skipped = res.get("skipped")
        vals = [] if skipped else _scalars(res)
        rows.append({"stage": name, "status": "skipped" if skipped else "done",
                     "seconds": res.get("seconds"),
                     "note": skipped or (f"{len(vals)} results below" if vals else "")})
        for k, v in vals[:_MAX_RESULT_ROWS]:
            results.append({"stage": name, "quantity": _plain_name(k), "value": v})
        if len(vals) > _MAX_RESULT_ROWS:
            results.append({"stage": name, "quantity": "...",
                            "value": f"{len(vals) - _MAX_RESULT_ROWS} more in the stage's "
                                     "section"})
    total = sum(r["seconds"] or 0.0 for r in rows)
    tables = [Table(rows, columns={"stage": "stage", "status": "status", "seconds": "time",
                                   "note": "note"}, units={"seconds": "s"},
                    formats={"seconds": ".1f"}, max_rows=None,
                    caption="Every stage: done or skipped (with the reason) and its time")]
    if results:
        tables.append(Table(results, columns={"stage": "stage", "quantity": "quantity",
                                              "value": "value"}, max_rows=None,
                            caption="What each stage returned (numbers as the stage reported "
                                    "them; the stage sections below explain them)"))
    rep.add_section(
        "Stages",
        text=(f"{len(rows)} stages; {total:.0f} s in the stages, {ctx.seconds:.0f} s wall time "
              f"for the whole run (including start-up of Prefect and Dask)."),
        tables=tables)


_PARAMS = (("x0_px", "principal point x0", "px"), ("y0_px", "principal point y0", "px"),
           ("alpha_x_px", "focal scale alpha_x", "px"), ("rotation_deg", "rotation", "deg"),
           ("tilt_deg", "tilt", "deg"))


def calibration_section(rep: Report, ctx: DemoContext) -> None:
    """Evaluation against truth: each twin camera's calibration (fitted blind, from the sun in
    its own images) against its true camera model (seed section 3.6.3)."""
    calib = {k.split("/", 1)[1]: v for k, v in ctx.stages.items()
             if k.startswith("calibrate/") and isinstance(v, dict)}
    done = {k: v for k, v in calib.items() if "true_rmse_px" in v}
    skipped = [f"`{k}`: {v['skipped']}" for k, v in calib.items() if "skipped" in v]
    if not calib:
        rep.add_section("Calibration: evaluation against truth (the twin's true cameras)", text=(
            "No twin in this run (`--no-twin`), so there is no true camera to compare with."))
        return
    acc = [{"camera": k, "n_points": v.get("n_points"), "n_off_track": v.get("n_off_track"),
            "fit_rmse_px": v.get("fit_rmse_px"), "true_rmse_px": v.get("true_rmse_px"),
            "true_max_px": v.get("true_max_px"), "model_stage": v.get("model_stage"),
            "calibration_id": v.get("calibration_id")} for k, v in done.items()]
    params = []
    for k, v in done.items():
        for key, label, unit in _PARAMS:
            f, t = v["fitted"].get(key), v["truth"].get(key)
            if f is None or t is None:
                continue
            d = float(f) - float(t)
            if unit == "deg" and key == "rotation_deg":
                d = (d + 180.0) % 360.0 - 180.0
            params.append({"camera": k, "parameter": label, "unit": unit, "fitted": f,
                           "true": t, "error": d})
    tables = [
        Table(acc, columns={"camera": "camera", "n_points": "sun points",
                            "n_off_track": "off-track points", "fit_rmse_px": "fit RMSE",
                            "true_rmse_px": "true RMSE to 75 deg zenith",
                            "true_max_px": "true max error", "model_stage": "model stage",
                            "calibration_id": "calibration id"},
              units={"fit_rmse_px": "px", "true_rmse_px": "px", "true_max_px": "px"},
              formats={"fit_rmse_px": ".3f", "true_rmse_px": ".3f", "true_max_px": ".3f"},
              caption="Accuracy: residual of the sun-track fit, and the true pixel error over "
                      "the sky (both models projected up to 75 deg zenith)"),
        Table(params, columns={"camera": "camera", "parameter": "parameter", "unit": "unit",
                               "fitted": "fitted", "true": "true",
                               "error": "fitted - true"},
              formats={"fitted": ".3f", "true": ".3f", "error": "+.3f"},
              caption="Fitted against true camera parameters (eq. 3.8 model)"),
    ]
    rep.add_section(
        "Calibration: evaluation against truth (the twin's true cameras)",
        text=("Every twin camera is calibrated from the sun in its own images of the clear day "
              "before the demo day (seed chapter 3) and compared with the twin's true camera "
              "model: the true error is the pixel distance between where the two models put the "
              "same sky direction (seed section 3.6.3)."),
        tables=tables if acc else None, notes=skipped or None)


def archive_section(rep: Report, ctx: DemoContext) -> None:
    """``skycast info``: every image cube, sensor table, product and quarantine list."""
    rep.add_section(
        "Archive", text=f"`skycast info {ctx.archive}`: time ranges, counts and gaps (intervals "
                        "longer than 1.5 times the median interval).",
        tables=Table(ctx.summary, columns={
            "site": "site", "kind": "kind", "name": "name", "start": "start (UTC)",
            "end": "end (UTC)", "count": "count", "gaps": "gaps", "detail": "detail"},
            max_rows=None))

def quarantine_section(rep: Report, ctx: DemoContext) -> None:
    """Inputs not ingested, or values masked, with the reason."""
    sites = list(dict.fromkeys(r["site"] for r in ctx.summary))
    rows = [{"site": s, **q, "recorded": _time_or_text(q.get("recorded"))}
            for s in sites for q in ctx.arc.quarantined(s)]
    rep.add_section(
        "Quarantine",
        text=("Inputs that were not ingested, or values that were masked as NaN, each with the "
              "reason; nothing else was changed." if rows else
              "No input was quarantined."),
        tables=Table(rows, columns={"site": "site", "kind": "kind", "source": "source",
                                    "reason": "reason", "recorded": "recorded (UTC)"})
        if rows else None)


def previews_section(rep: Report, ctx: DemoContext) -> None:
    """The middle preview of every camera's image cube."""
    figs = []
    real = _real_ids(ctx)
    for r in ctx.summary:
        if r["kind"] != "images" or not r["count"]:
            continue
        ds = ctx.arc.previews(r["site"], r["name"])
        n = ds.sizes.get("time", 0)
        if n == 0:
            continue
        i = n // 2
        img = np.asarray(ds["preview"].isel(time=i).values)
        t = np.datetime_as_string(ds["time"].values[i], unit="s")
        figs.append(ReportFigure(
            image_png(img, max_size_px=512),
            caption=f"{r['site']}/{r['name']} at {t}Z (image {i + 1} of {n}; "
                    f"{_origin(r, real)})",
            name=f"preview_{slugify(r['site'])}_{slugify(r['name'])}.png"))
    rep.add_section(
        "Camera previews",
        text=("Tone-mapped previews (display-referred 8-bit; the archive keeps the HDR "
              "radiance), the middle image of each camera's cube." if figs else
              "No image cube in the archive.") + _no_real_text(ctx, "images", "images"),
        figures=figs or None)


def _series_variable(ds) -> str | None:
    names = [v for v in ds.data_vars if ds[v].dims == ("time", "station")]
    return next((v for v in SERIES_VARIABLES if v in names), names[0] if names else None)


def series_section(rep: Report, ctx: DemoContext) -> None:
    """One time-series figure per sensor network (all stations, or an even sample of them)."""
    figs = []
    real = _real_ids(ctx)
    for r in ctx.summary:
        if r["kind"] != "sensors" or not r["count"]:
            continue
        site, net = r["site"], r["name"]
        ds = ctx.arc.sensors(site, net)
        var = _series_variable(ds)
        if var is None:
            continue
        da = ds[var]
        window = ctx.series_windows.get((site, net))
        if window:
            da = da.sel(time=slice(*window))
        if da.sizes["time"] == 0:
            continue
        unit = da.attrs.get("units", "")
        fig, said = time_series_figure(
            da["time"].values, da.transpose("time", "station"),
            [str(s) for s in da["station"].values],
            ylabel=f"{var} [{unit}]" if unit else var,
            title=f"{site}/{net}: {da.attrs.get('long_name', var)}")
        where = f" from {window[0]} to {window[1]}" if window else ""
        figs.append(ReportFigure(fig, name=f"series_{slugify(site)}_{slugify(net)}.png",
                                 caption=f"{site}/{net} ({_origin(r, real)}), {var} "
                                         f"[{unit or '-'}] over time (UTC){where}"
                                         f"{'; ' + said if said else ''}; one line per "
                                         "station, named in the legend."))
    rep.add_section("Station time series",
                    text=("Every sensor network in the archive, one variable each (GHI where "
                          "measured)." if figs else "No sensor table in the archive.")
                    + _no_real_text(ctx, "sensors", "sensor files"),
                    figures=figs or None)

def _stage_section(key: str, title: str, stage_prefix: str) -> Callable[[Report, DemoContext],
                                                                         None]:
    def section(rep: Report, ctx: DemoContext) -> None:
        content = ctx.sections.get(key)
        if content is not None:
            _content_section(rep, content)
            return
        skipped = {k: v["skipped"] for k, v in ctx.stages.items()
                   if k.startswith(stage_prefix) and isinstance(v, dict) and "skipped" in v}
        if skipped:
            rep.add_section(title, text="Not run: " + "; ".join(
                f"{k}: {v}" for k, v in skipped.items()))

    section.__name__ = f"{key}_section"
    return section


_DEFAULT_REASONS = {
    "hyta": ("it needs no calibration and no solar geometry, its parameters are the published "
             "ones (Li et al. 2011; none was set on this project's images), and it scored the "
             "best pixel accuracy of the methods on real labelled sky patches (SWIMSEG), "
             "above the fixed thresholds and the twin-trained model"),
}
"""Why a method is the default, as docs/DETECT.md ('Why ... is the default') measured it."""


def _detector_note() -> str:
    """Why the default detector is the default: the method read from the registry
    (``skycast.detect.interface.DEFAULT_METHOD``), the reasons from docs/DETECT.md."""
    from skycast.detect.interface import DEFAULT_METHOD

    why = _DEFAULT_REASONS.get(DEFAULT_METHOD)
    why = f": {why}" if why else ""
    return (f"The default detector is `{DEFAULT_METHOD}` (`skycast.detect.interface."
            f"DEFAULT_METHOD`){why}. It was chosen on real labelled sky images, not on the "
            "twin, so it need not score best in the twin's method table above (the twin's "
            "clear sky is more uniform in colour than a real one). `--method auto`, which the "
            "demo runs, uses `csl` where a clear-sky library and a calibration exist and the "
            "default otherwise. The real-image scores and the command that measures them "
            "(`python docs/make_detect_figures.py --parts swimseg`) are in docs/DETECT.md.")


def detect_section(rep: Report, ctx: DemoContext) -> None:
    """The detection stage's content and a note on the default detector."""
    _stage_section("detect", "Cloud detection", "detect/")(rep, ctx)
    if ctx.sections.get("detect") is not None and rep.sections:
        rep.sections[-1].notes.append(_detector_note())


DEMO_SECTIONS: list[Callable[[Report, DemoContext], None]] = [
    headline_section, stages_section, calibration_section, detect_section,
    _stage_section("motion", "Cloud motion", "motion/"),
    _stage_section("height", "Cloud height from two cameras", "height"),
    _stage_section("forecast", "Forecasts and their skill", "forecast"),
    _stage_section("characterise", "Camera characterisation", "characterise/"),
    archive_section, quarantine_section, previews_section, series_section,
]
"""The demo report's sections in page order; a stage appends its own section function."""
