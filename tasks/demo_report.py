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
from skycast.tasks.report import write_report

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


_RESULT_SKIP = ("seconds", "skipped", "fitted", "truth")


def stages_section(rep: Report, ctx: DemoContext) -> None:
    """What each stage did and how long it took."""
    rows = []
    for name, res in ctx.stages.items():
        res = res if isinstance(res, dict) else {"result": res}
        skipped = res.get("skipped")
        rows.append({
            "stage": name, "status": "skipped" if skipped else "done",
            "seconds": res.get("seconds"),
            "result": skipped or {k: v for k, v in res.items() if k not in _RESULT_SKIP},
        })
    total = sum(r["seconds"] or 0.0 for r in rows)
    rep.add_section(
        "Stages",
        text=(f"{len(rows)} stages; {total:.0f} s in the stages, {ctx.seconds:.0f} s wall time "
              f"for the whole run (including start-up of Prefect and Dask)."),
        tables=Table(rows, columns={"stage": "stage", "status": "status", "seconds": "time",
                                    "result": "result"}, units={"seconds": "s"},
                     formats={"seconds": ".1f"}, max_rows=None))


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
            caption=f"{r['site']}/{r['name']} at {t}Z (image {i + 1} of {n})",
            name=f"preview_{slugify(r['site'])}_{slugify(r['name'])}.png"))
    rep.add_section(
        "Camera previews",
        text=("Tone-mapped previews (display-referred 8-bit; the archive keeps the HDR "
              "radiance), the middle image of each camera's cube." if figs else
              "No image cube in the archive."),
        figures=figs or None)


def _series_variable(ds) -> str | None:
    names = [v for v in ds.data_vars if ds[v].dims == ("time", "station")]
    return next((v for v in SERIES_VARIABLES if v in names), names[0] if names else None)


def series_section(rep: Report, ctx: DemoContext) -> None:
    """One time-series figure per sensor network (all stations, or an even sample of them)."""
    figs = []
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
                                 caption=f"{site}/{net}, {var}{where}"
                                         f"{' (' + said + ')' if said else ''}."))
    rep.add_section("Station time series",
                    text=("Every sensor network in the archive, one variable each (GHI where "
                          "measured)." if figs else "No sensor table in the archive."),
                    figures=figs or None)


def _content_section(rep: Report, content: dict) -> None:
    """One stage's report content (``tables``/``figures`` as name -> DataFrame / Figure / PNG
    bytes, or lists) as a section."""
    tables = content.get("tables") or {}
    figures = content.get("figures") or {}
    if isinstance(tables, dict):
        tables = [Table(df, caption=str(name)) for name, df in tables.items() if df is not None]
    if isinstance(figures, dict):
        figures = [ReportFigure(f, caption=str(name), name=f"{slugify(str(content['title']))[:32]}_{slugify(str(name))[:40]}.png")
                   for name, f in figures.items() if f is not None]
    rep.add_section(content["title"], text=content.get("text", ""), tables=tables,
                    figures=figures, notes=content.get("notes"))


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


DEMO_SECTIONS: list[Callable[[Report, DemoContext], None]] = [
    stages_section, calibration_section,
    _stage_section("detect", "Cloud detection", "detect/"),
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
    rep = Report("skycast demo report", intro=(
        f"Archive `{archive}`. Every stage that exists, on the embedded defaults: the synthetic "
        f"twin with its ground truth, calibration against it, and the real recorded data."))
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
