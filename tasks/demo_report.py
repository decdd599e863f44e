"""The demo's report: one section per stage, built from the archive and the stages' results.

:func:`build_demo_report` reads the archive through ``Archive``'s public methods only (summary,
previews, sensors, quarantined) and returns a :class:`skycast.report.Report`;
:func:`write_demo_report` writes ``report.html`` (self-contained), ``report.md`` and the PNG
figures beside it.

A stage adds its section with one function appended to :data:`DEMO_SECTIONS`::

    def detection_section(rep: Report, ctx: DemoContext) -> None:
        res = ctx.stages.get("detect/usi1")
        rep.add_section("Cloud detection (chapter 4)", tables=[res],
                        text="Cloud fraction per camera against the twin's true classes.")

    DEMO_SECTIONS.append(detection_section)

Figures are capped in size and count (previews at most 512 px, time series decimated to at most
3000 samples and 24 stations per network), so the report takes seconds, not minutes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from skycast.report import Report, ReportFigure, Table, image_png, time_series_figure
from skycast.report.content import slugify
from skycast.report.figures import column_unit, long_table_figure
from skycast.tasks.report import write_report
from skycast.times import to_datetime64

__all__ = ["DEMO_SECTIONS", "DemoContext", "build_demo_report", "write_demo_report"]

SERIES_VARIABLES = ("ghi", "power", "current", "opaque_cloud_percent")
"""Variable plotted for a sensor network: the first of these it has, else its first variable."""


@dataclass
class DemoContext:
    """What every demo section may read: the archive, the stages' results and options."""

    archive: str
    stages: dict[str, dict]
    seconds: float
    series_windows: dict[tuple[str, str], tuple[str, str]] = field(default_factory=dict)
    sections: dict[str, dict] = field(default_factory=dict)
    """Report content of the science stages: stage name -> {title, text, tables, figures}."""
    _arc: object = field(default=None, init=False, repr=False)
    _summary: list[dict] | None = field(default=None, init=False, repr=False)

    @property
    def arc(self):
        """The archive, opened read-only once."""
        if self._arc is None:
            from skycast.storage.archive import Archive

            self._arc = Archive(self.archive, "r")
        return self._arc

    @property
    def summary(self) -> list[dict]:
        """``Archive.summary()``, read once."""
        if self._summary is None:
            self._summary = self.arc.summary()
        return self._summary


_RESULT_SKIP = ("seconds", "skipped", "fitted", "truth", "seconds_by_step")
_MAX_RESULT_ROWS = 12  # per stage in the results table


def _scalars(value, prefix: str = "", depth: int = 0) -> list[tuple[str, object]]:
    """(name, value) of a result's scalars, nested dicts flattened two levels deep with
    ``parent / child`` names (a nested ``skipped`` reason kept); lists are counted, deeper
    nests summarised."""
    out: list[tuple[str, object]] = []
    items = value.items() if isinstance(value, dict) else [("result", value)]
    for k, v in items:
        if k in _RESULT_SKIP and not (depth and k == "skipped"):
            continue
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            if depth >= 2:
                out.append((name, f"{len(v)} entries"))
            else:
                out.extend(_scalars(v, prefix=f"{name} / ", depth=depth + 1))
        elif isinstance(v, list | tuple):
            if len(v) <= 3 and all(isinstance(x, int | float | str) for x in v):
                out.append((name, ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x)
                                            for x in v)))
            else:
                out.append((name, f"{len(v)} values"))
        else:
            out.append((name, v))
    return out


def _plain_name(name: str) -> str:
    return name.replace("_", " ")


def _real_and_twin(ctx: DemoContext) -> tuple[list[dict], list[dict]]:
    """Archive rows of the real recorded data (ingested by ``images/<inst>`` and
    ``sensors/<site>/<network>`` stages) and of the rest (the twin)."""
    real_inst = {k.split("/", 1)[1] for k in ctx.stages if k.startswith("images/")}
    real_sens = {tuple(k.split("/")[1:3]) for k in ctx.stages if k.startswith("sensors/")}
    real, twin = [], []
    for r in ctx.summary:
        is_real = ((r["kind"] == "images" and r["name"] in real_inst)
                   or (r["kind"] == "sensors" and (r["site"], r["name"]) in real_sens))
        (real if is_real else twin).append(r)
    return real, twin


def _real_ids(ctx: DemoContext) -> set[tuple[str, str, str]]:
    real, _ = _real_and_twin(ctx)
    return {(r["site"], r["kind"], r["name"]) for r in real}


def _origin(row: dict, real: set) -> str:
    return ("real recorded data" if (row["site"], row["kind"], row["name"]) in real
            else "synthetic twin")


def _no_real_text(ctx: DemoContext, kind: str, what: str) -> str:
    """A plain sentence when no real recorded data of ``kind`` was ingested, else ""."""
    real, _ = _real_and_twin(ctx)
    if any(r["kind"] == kind for r in real):
        return ""
    return (f" No real recorded {what} were found (no `--data` folder, and no "
            "`../shared/data` beside the working folder): everything shown here is of the "
            "synthetic twin.")


def _rows_text(rows: list[dict]) -> str:
    parts = []
    for r in rows:
        if r["kind"] not in ("images", "sensors") or not r.get("count"):
            continue
        what = "images" if r["kind"] == "images" else "times"
        parts.append(f"{r['site']}/{r['name']} ({r['count']} {what})")
    return ", ".join(parts)


def _fmt(v, spec: str) -> str:
    return "–" if v is None or not np.isfinite(v) else format(v, spec)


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


def _time_or_text(value):
    try:
        return pd.Timestamp(value)
    except (TypeError, ValueError):
        return value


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


LONG_TABLE_ROWS = 40
"""Tables longer than this are shown as a figure, the table itself linked as a CSV file."""


def _naive_utc(idx: pd.DatetimeIndex) -> np.ndarray:
    """datetime64 UTC values of an index, aware or naive (naive: UTC already)."""
    return to_datetime64(idx, source="times", timezone="UTC")


def _long_table(rep: Report, df: pd.DataFrame, name: str, title: str) -> ReportFigure | None:
    """A figure of a long per-time table's numeric columns, the table attached as CSV."""
    t = None
    if isinstance(df.index, pd.DatetimeIndex):
        t = _naive_utc(df.index)
    elif "time" in df.columns:
        t = _naive_utc(pd.DatetimeIndex(df["time"]))
    csv = rep.attach(f"{slugify(title)[:32]}_{slugify(name)[:40]}.csv",
                     df.to_csv(index=isinstance(df.index, pd.DatetimeIndex)).encode("utf-8"))
    if t is None:
        return None
    num = {c: df[c].to_numpy(dtype=float) for c in df.columns
           if c != "time" and pd.api.types.is_numeric_dtype(df[c])}
    if not num:
        return None
    fig = long_table_figure(t, num, title=f"{title}: {name}")
    shown = list(num)[:6]
    units = ", ".join(f"{c} [{column_unit(c)}]" if column_unit(c) else c for c in shown)
    return ReportFigure(fig, name=csv.replace(".csv", ".png"), caption=(
        f"{name}: {len(df)} rows from {pd.Timestamp(t.min()):%H:%M} to "
        f"{pd.Timestamp(t.max()):%H:%M} UTC, one panel per column ({units}); every row and "
        f"column is in {csv}, linked in the text above."))


def _content_section(rep: Report, content: dict) -> None:
    """One stage's report content (``tables``/``figures`` as name -> DataFrame / Figure / PNG
    bytes, or lists) as a section. Tables of more than :data:`LONG_TABLE_ROWS` rows become a
    figure of their columns over time and a CSV file linked from the text."""
    title = str(content["title"])
    tables = content.get("tables") or {}
    figures = content.get("figures") or {}
    if not isinstance(tables, dict):
        tables = {f"table {k + 1}": t for k, t in enumerate(
            tables if isinstance(tables, list) else [tables])}
    if isinstance(figures, dict):
        figures = [f if isinstance(f, ReportFigure) else ReportFigure(
            f, caption=str(name), name=f"{slugify(title)[:32]}_{slugify(str(name))[:40]}.png")
            for name, f in figures.items() if f is not None]
    else:
        figures = list(figures)
    shown, long_figs, links = [], [], []
    for name, df in tables.items():
        if df is None:
            continue
        if isinstance(df, pd.DataFrame) and len(df) > LONG_TABLE_ROWS:
            fig = _long_table(rep, df, str(name), title)
            links.append(f"[{list(rep.files)[-1]}]({list(rep.files)[-1]}) ({len(df)} rows)")
            if fig is not None:
                long_figs.append(fig)
            continue
        shown.append(df if isinstance(df, Table) else Table(df, caption=str(name)))
    text = content.get("text", "")
    if links:
        text += "\n\nPer-time tables, as figures below and in full as CSV files beside " \
                "this page: " + ", ".join(links) + "."
    rep.add_section(title, text=text, tables=shown, figures=[*figures, *long_figs],
                    notes=content.get("notes"))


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


def build_demo_report(archive: str, stages: dict, seconds: float, *,
                      series_windows: dict[tuple[str, str], tuple[str, str]] | None = None,
                      sections: dict[str, dict] | None = None) -> Report:
    """The demo report of ``archive`` after a run whose stages returned ``stages``.

    Parameters
    ----------
    archive : str
        Archive path or fsspec URL.
    stages : dict
        Stage name to its result dict (``seconds`` is its time [s], ``skipped`` a reason).
    seconds : float
        Wall time of the whole run [s].
    series_windows : dict, optional
        ``{(site, network): (start, end)}`` UTC windows of time-series figures (default: all).
    sections : dict, optional
        Report content of the science stages (:func:`skycast.flows.demo_stages.science_stages`).
    """
    ctx = DemoContext(archive, stages, seconds, dict(series_windows or {}), dict(sections or {}))
    real, _ = _real_and_twin(ctx)
    rep = Report("skycast demo report", intro=(
        f"Archive `{archive}`. Every stage that exists, on the embedded defaults: "
        + ("the synthetic twin (its ground truth used only to score the stages that say so; "
           "the cameras calibrated blind from their own images)"
           if "twin" in stages else "no twin")
        + (", and the real recorded data found." if real else
           "; no real recorded data was found.")))
    for section in DEMO_SECTIONS:
        section(rep, ctx)
    return rep


def write_demo_report(archive: str, out_dir: str, stages: dict, seconds: float, *,
                      series_windows: dict[tuple[str, str], tuple[str, str]] | None = None,
                      sections: dict[str, dict] | None = None) -> dict[str, str]:
    """Build the demo report and write ``report.html``, ``report.md`` and the figures.

    Returns
    -------
    dict
        ``{"html": path, "markdown": path, "figures": [path, ...]}``.
    """
    rep = build_demo_report(archive, stages, seconds, series_windows=series_windows,
                            sections=sections)
    return write_report(rep, out_dir)
