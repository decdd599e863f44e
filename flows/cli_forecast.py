"""``skycast forecast``, ``skycast evaluate``, ``skycast forecast-folder`` and ``skycast compare``
(seed chapters 6 and 7).

- ``forecast --archive A --site S --instrument I --domain D`` forecasts every image of a window
  and stores ``forecast/<instrument>`` (docs/FORECAST.md);
- ``evaluate --archive A --site S --instrument I`` verifies that product against the site's
  measurements and stores ``forecast_verification/<instrument>``;
- ``forecast-folder IMAGES_DIR --time-pattern P --site SITE.yaml --measurements GHI.csv
  --horizons 5,10,15 --json`` forecasts GHI at the camera from images and a measurement series
  only, and prints ``horizons_min``, ``forecasts`` ([{"issue_time", "horizon_min", "ghi"}]),
  ``n_images`` and what was skipped and why;
- ``compare EXPERIMENT.yaml --out DIR`` compares instruments over days: CSV, PNG and
  ``DIR/report.html``.

With ``--json`` each prints exactly one JSON object on stdout (NaN as null).
"""

from __future__ import annotations

from typing import Annotated

import typer

from skycast.flows.cli_common import (
    Engine,
    EngineOption,
    JsonOption,
    check_archive_url,
    check_horizons,
    check_safe_id,
    check_timezone,
    check_window,
    config_path,
    emit_json,
    exit_partial,
    flow_failures,
    gap,
    parse_floats,
    stdout_console,
    usage_error,
)


def _method(name: str | None) -> str | None:
    from skycast.forecast.interface import get_method
    from skycast.registry import UnknownMethodError

    if name is None:
        return None
    try:
        get_method(name)
    except UnknownMethodError as exc:
        raise usage_error("--method", str(exc)) from None
    return name


def _height(value: str) -> str | float:
    if value in ("auto", "product", "ceilometer", "truth"):
        return value
    try:
        h = float(value)
    except ValueError:
        raise usage_error("--height", f"{value!r}: auto, product, ceilometer, truth (twin) or "
                          "a height in metres") from None
    if not h > 0:
        raise usage_error("--height", f"{value}: a height must be > 0 m")
    return h


def _choice(value: str, option: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise usage_error(option, f"{value!r}: use one of {', '.join(choices)}")
    return value


def _hint(engine: Engine) -> str:
    """What to try after a failure of the flow (never "use --engine local" after a local run)."""
    if engine is Engine.prefect:
        return "nothing was stored; rerun, or use --engine local (-v shows the traceback)"
    return "nothing was stored; run again with -v for the traceback"


def _print_records(title: str, records: list[dict], keys: tuple[str, ...]) -> None:
    from rich.table import Table

    from skycast.flows.cli_common import clean_json

    tab = Table(title=title)
    for k in keys:  # words in the headers, so that a narrow table wraps them, not cuts them
        tab.add_column(k.replace("_", " "), justify="right", overflow="fold")
    for r in clean_json(records):
        tab.add_row(*["-" if r.get(k) is None else (f"{r[k]:.4g}" if isinstance(r[k], float)
                                                      else str(r[k])) for k in keys])
    stdout_console().print(tab)


def forecast_cmd(
    archive: Annotated[str, typer.Option("--archive", help="Archive path or URL")],
    site: Annotated[str, typer.Option("--site", help="Site id")],
    instrument: Annotated[str, typer.Option("--instrument", help="Camera id")],
    domain: Annotated[str, typer.Option(
        "--domain", help="Domain YAML, or the id of a shipped domain (twin-plant, "
        "twin-ucsd-demo)", callback=lambda v: config_path(v, "domains", "--domain"))],
    start: Annotated[str | None, typer.Option(help="First issue time (ISO, UTC)")] = None,
    end: Annotated[str | None, typer.Option(help="Last issue time (ISO, UTC)")] = None,
    method: Annotated[str | None, typer.Option(help="Forecast method (registry name; default "
                                               "raytrace)")] = None,
    camera: Annotated[str, typer.Option(help="auto (the stored calibration, else the instrument "
                                        "config's nominal camera), calibration, nominal or "
                                        "truth (twin: truth-assisted)")] = "auto",
    classes: Annotated[str, typer.Option(help="product (skycast detect), detect (run the "
                                         "default detector) or truth (twin)")] = "product",
    height: Annotated[str, typer.Option(help="Cloud height: auto, product, ceilometer, truth "
                                        "(twin: truth-assisted) or metres")] = "auto",
    horizons_min: Annotated[str | None, typer.Option("--horizons-min", help="Horizons in "
                                                     "minutes (default 0 to 15 every 0.5)")]
    = None,
    issue_every_s: Annotated[float | None, typer.Option("--issue-every-s", help="At most one "
                                                        "issue per this many seconds")] = None,
    shadow_maps: Annotated[bool, typer.Option("--shadow-maps", help="Keep shadow-map snapshots "
                                              "(every 20th issue)")] = False,
    engine: EngineOption = Engine.prefect,
    dask_address: Annotated[str | None, typer.Option(help="Existing Dask scheduler")] = None,
    as_json: JsonOption = False,
) -> None:
    """Forecast GHI, POA, power and clear-sky index for a domain's targets (chapter 6)."""
    check_archive_url(archive)
    check_safe_id(site, "--site")
    check_safe_id(instrument, "--instrument")
    _choice(camera, "--camera", ("auto", "calibration", "nominal", "truth"))
    _choice(classes, "--classes", ("product", "detect", "truth"))
    hz = None
    if horizons_min is not None:
        hz = sorted(60.0 * h for h in parse_floats(horizons_min, "--horizons-min", minimum=0.0))
        check_horizons(hz, "--horizons-min", unit_s=60.0)
    if issue_every_s is not None and not issue_every_s > 0:
        raise usage_error("--issue-every-s", f"{issue_every_s}: must be > 0")
    check_window(start, end)
    from skycast.flows.checks import (
        check_domain_site,
        existing_archive,
        require_images_in,
        require_instrument,
    )

    arc = existing_archive(archive)
    require_instrument(arc, site, instrument)
    require_images_in(arc, site, instrument, start, end, days=False)
    check_domain_site(domain, site)
    from skycast.flows.forecast import run_forecast

    with flow_failures("the forecast flow", _hint(engine)):
        out = run_forecast(archive, site, instrument, domain, start=start, end=end,
                           issue_every_s=issue_every_s, engine=engine.value,
                           dask_address=dask_address, method=_method(method), camera=camera,
                           classes=classes, height=_height(height), horizons_s=hz,
                           shadow_maps=shadow_maps, snapshot_every=20 if shadow_maps else 0)
    if as_json:
        emit_json(out)
        return
    from skycast.flows.cli_common import clean_json

    stdout_console().print_json(data=clean_json(out))


def evaluate_cmd(
    archive: Annotated[str, typer.Option("--archive", help="Archive path or URL")],
    site: Annotated[str, typer.Option("--site", help="Site id")],
    instrument: Annotated[str, typer.Option("--instrument", help="Camera id of the forecast")],
    start: Annotated[str | None, typer.Option(help="First issue day or time (UTC)")] = None,
    end: Annotated[str | None, typer.Option(help="Last issue day or time (UTC)")] = None,
    variable: Annotated[str, typer.Option(help="kt, ghi or power")] = "kt",
    reference: Annotated[str, typer.Option(help="Baseline: persistence, smart_persistence or "
                                           "window_mean_kt")] = "persistence",
    targets: Annotated[str | None, typer.Option(help="Comma-separated target ids (default: "
                                                "every measured target)")] = None,
    no_write: Annotated[bool, typer.Option("--no-write", help="Do not store the metrics")]
    = False,
    truth: Annotated[bool, typer.Option("--truth", help="Verify the truth-assisted forecast "
                                        "forecast/<instrument>_truth (made with --camera, "
                                        "--classes or --height truth)")] = False,
    engine: EngineOption = Engine.prefect,
    dask_address: Annotated[str | None, typer.Option(help="Existing Dask scheduler")] = None,
    as_json: JsonOption = False,
) -> None:
    """Verify forecast/<instrument> against the measurements (sections 6.5.2, 7.3)."""
    check_archive_url(archive)
    check_safe_id(site, "--site")
    check_safe_id(instrument, "--instrument")
    _choice(variable, "--variable", ("kt", "ghi", "power"))
    _choice(reference, "--reference", ("persistence", "smart_persistence", "window_mean_kt"))
    tg = [t.strip() for t in targets.split(",") if t.strip()] if targets else None
    for t in tg or []:
        check_safe_id(t, "--targets")
    check_window(start, end)
    from skycast.flows.checks import existing_archive, require_instrument

    require_instrument(existing_archive(archive), site, instrument)
    from skycast.flows.forecast import run_evaluate

    with flow_failures("the evaluation", _hint(engine)):
        out = run_evaluate(archive, site, instrument, start=start, end=end,
                           engine=engine.value, dask_address=dask_address, variable=variable,
                           reference=reference, targets=tg, write=not no_write,
                           product=f"forecast/{instrument}_truth" if truth else None)
    if as_json:
        emit_json(out)
        return
    _print_records(f"{site}/{instrument}: {variable} vs {reference}", out["horizons"],
                   ("horizon_s", "n", "mae", "rmse", "nmae", "pearson", "spearman", "skill",
                    "reference_mae"))


def forecast_folder_cmd(
    images_dir: Annotated[str, typer.Argument(help="Folder of timestamped sky JPEG/PNG images")],
    time_pattern: Annotated[str, typer.Option(
        "--time-pattern", help="strptime pattern of the whole file name, e.g. "
        "%Y%m%d_%H%M%S.jpg; its times are in --timezone")],
    site: Annotated[str, typer.Option(
        "--site", help="Site YAML (id, latitude, longitude, altitude_m, camera_timezone), or "
        "the id of a shipped site (wahrsis-ntu, stanford-skippd)",
        callback=lambda v: config_path(v, "sites", "--site"))],
    measurements: Annotated[str, typer.Option(
        "--measurements", help="CSV time_utc,ghi [W m-2] measured at the camera; each issue "
        "uses only rows at or before it: smart persistence needs a row within max(60 s, two "
        "cadences), the kt modes and the two-hour mean the two hours before it")],
    horizons: Annotated[str, typer.Option("--horizons", help="Horizons in minutes, "
                                          "comma-separated")] = "5,10,15",
    issue_every_min: Annotated[float, typer.Option("--issue-every-min", help="At most one "
                                                   "issue per this many minutes")] = 1.0,
    timezone: Annotated[str | None, typer.Option(
        "--timezone", help="Zone of the file-name times: an IANA name (Asia/Singapore) or a UTC "
        "offset (UTC+08:00) [default: the site's camera_timezone, else UTC]",
        callback=lambda v: check_timezone(v, "--timezone"))] = None,
    cloud_height_m: Annotated[float | None, typer.Option(
        "--cloud-height-m", help="Cloud height above the camera [m] [default: an assumed "
        "1500 m; one camera cannot measure it, and for a forecast at the camera it cancels]")]
    = None,
    projection: Annotated[str, typer.Option(
        "--projection", help="Lens projection (eq. 3.8): equisolid, equidistant, "
        "stereographic or orthographic")] = "equisolid",
    rotation_deg: Annotated[float | None, typer.Option(
        "--rotation-deg", help="Camera rotation [deg] as calibrate-track reports it (0: image "
        "up is north); given, the orientation is not fitted [default: fitted to the sun "
        "found in up to 300 images, else assumed 0]")] = None,
    mirrored: Annotated[bool | None, typer.Option(
        "--mirrored/--not-mirrored", help="Mirror image (a dome mirror) [default: fitted to "
        "the sun with the rotation, else not mirrored]")] = None,
    class_kt: Annotated[str, typer.Option(
        "--class-kt", help="Clear-sky index of clear, thin and thick sky in the image "
        "forecast: modes (the kt modes of the last two hours, seed section 6.4) or learned "
        "(fitted on the issuer's own verified forecasts, shrunk toward the kt modes)")]
    = "modes",
    csv_out: Annotated[str | None, typer.Option(
        "--csv", help="Write OUT.csv: one row per issue and horizon, columns time_utc (valid "
        "time), horizon_s, forecast, observed (empty when not measured), reference (smart "
        "persistence), issue_time_utc, forecast_images, forecast_statistics, sun_zenith_deg "
        "[W m-2, deg]; `skycast evaluate-table OUT.csv` reads it as it is")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Worker processes [default: min(2, CPU cores)]")] = None,
    as_json: JsonOption = False,
) -> None:
    """Forecast GHI at the camera from images and a GHI series only (no calibration).

    Each issue (a measurement time inside the image sequence) uses the latest image at or
    before it (at most max(2 image cadences, 120 s) old) and only measurements up to it; the
    image forecast is blended with smart persistence and the two-hour mean kt by weights fitted
    on the issuer's earlier, verified forecasts (docs/FORECAST.md).
    """
    from pathlib import Path

    from skycast.camera.model import PROJECTIONS

    hz = parse_floats(horizons, "--horizons", minimum=0.0)
    check_horizons([60.0 * h for h in hz], "--horizons", unit_s=60.0)
    if not issue_every_min > 0:
        raise usage_error("--issue-every-min", f"{issue_every_min}: must be > 0")
    if cloud_height_m is not None and not cloud_height_m > 0:
        raise usage_error("--cloud-height-m", f"{cloud_height_m}: must be > 0")
    if workers is not None and workers < 1:
        raise usage_error("--workers", f"{workers}: at least 1")
    lenses = [p for p in PROJECTIONS if p != "perspective"]
    if projection not in lenses:
        raise usage_error("--projection", f"{projection!r}: use one of {', '.join(lenses)}")
    if class_kt not in ("learned", "modes"):
        raise usage_error("--class-kt", f"{class_kt!r}: use learned or modes")
    if not Path(measurements).is_file():
        raise usage_error("--measurements", f"{measurements}: no such file")
    if not Path(images_dir).is_dir():
        raise usage_error("IMAGES_DIR", f"{images_dir}: not a folder")
    if csv_out is not None and Path(csv_out).is_dir():
        raise usage_error("--csv", f"{csv_out}: is a folder; give a file name")
    from skycast.flows.cli_common import stage_progress
    from skycast.tasks.forecast_folder import run_forecast_folder

    with stage_progress() as on_progress:
        out = run_forecast_folder(images_dir, time_pattern, site, measurements, hz,
                                  issue_every_min=issue_every_min,
                                  cloud_height_m=cloud_height_m, workers=workers,
                                  timezone=timezone, projection=projection,
                                  rotation_deg=rotation_deg, mirrored=mirrored,
                                  class_kt=class_kt, table=csv_out is not None,
                                  on_progress=on_progress)
    table = out.pop("table", None)
    if csv_out is not None:
        from skycast.storage.evaluation_tables import write_evaluation_table

        out["csv"] = {"path": csv_out, "rows": write_evaluation_table(csv_out, table)}
    if as_json:
        emit_json(out)
        return
    typer.echo(f"{out['n_issues']} issues from {out['n_images']} images")
    for what, counts in (("issues forecast from the measurements only (fallbacks)",
                          out["fallbacks"]), ("skipped", out["skipped"])):
        said = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in counts.items() if n)
        typer.echo(f"{what}: {said or 'none'}")
    if csv_out is not None:
        typer.echo(f"wrote {out['csv']['rows']} rows to {csv_out} (skycast evaluate-table "
                   f"{csv_out})")
    _print_records("in-sample verification (W m-2)", out["verification"]["horizons"],
                   ("horizon_min", "n", "rmse_forecast", "rmse_smart_persistence",
                    "rmse_mean_kt_2h", "skill_forecast_vs_smart_persistence",
                    "skill_forecast_vs_mean_kt_2h"))


def compare_cmd(
    experiment: Annotated[str, typer.Argument(
        help="Experiment YAML, or the id of a shipped experiment (usi-vs-tsi-twin)",
        callback=lambda v: config_path(v, "experiments", "EXPERIMENT"))],
    out: Annotated[str | None, typer.Option("--out", help="Output folder (default "
                                            "out/compare-<id>)")] = None,
    engine: EngineOption = Engine.local,
    dask_address: Annotated[str | None, typer.Option(help="Existing Dask scheduler")] = None,
    as_json: JsonOption = False,
) -> None:
    """Compare instruments over days: table 6.3, figures 7.4-7.8, an HTML report (chapter 7)."""

    from skycast.flows.checks import validate_comparison
    from skycast.flows.compare import run_comparison
    from skycast.tasks.compare import load_experiment

    exp = load_experiment(experiment)
    folder = out or f"out/compare-{exp.id}"
    validate_comparison(exp, folder, experiment)  # before the first forecast is written
    with flow_failures("the comparison", _hint(engine)):
        res = run_comparison(exp, folder, engine=engine.value, dask_address=dask_address)
    gaps = [gap("compare", reason, day=d) for d, reason in (res.get("days") or {}).items()
            if isinstance(reason, str)]  # a day without issues of every instrument
    if gaps:
        res["partial"] = gaps
    if as_json:
        emit_json(res)
        exit_partial(gaps)
        return
    typer.echo(f"report: {res['report']}")
    for k, v in res["instruments"].items():
        _print_records(f"{k}", [r for r in v["horizons"] if r["horizon_s"] % 300 == 0],
                       ("horizon_s", "n", "pearson", "reference_pearson", "nmae",
                        "reference_nmae", "skill"))
    st = res["intervals"]
    if res.get("truth_assisted"):
        typer.echo(f"truth_assisted: {res['truth_assisted']} (an upper bound, not blind)")
    typer.echo(f"{int(100 * st['confidence'])} % block-bootstrap intervals ({st['n_blocks']} "
               f"blocks of {st['block_s']:g} s, {st['n_resamples']} resamples, seed "
               f"{st['seed']}):")
    for r in res["intervals_at_table_horizons"]:
        typer.echo(f"  {r['horizon_s'] / 60:>4g} min  {r['metric']:<7} {r['forecast']:<14} "
                   f"{r['estimate']:7.3f}  [{r['lo']:7.3f}, {r['hi']:7.3f}]  n={r['n']}")
    exit_partial(gaps)


def register(app: typer.Typer) -> None:
    """Add ``forecast``, ``evaluate``, ``forecast-folder`` and ``compare``."""
    app.command("forecast")(forecast_cmd)
    app.command("evaluate")(evaluate_cmd)
    app.command("forecast-folder")(forecast_folder_cmd)
    app.command("compare")(compare_cmd)
