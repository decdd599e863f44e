"""``skycast calibrate-track``, ``skycast calibrate`` and ``skycast calibrate-uncertainty``
(camera calibration, seed chapter 3).

``calibrate-track`` fits a given sun track and prints the result (one JSON object with
``--json``: the contract documented in ``docs/CALIBRATION.md``); it needs neither Prefect nor an
archive. ``calibrate`` detects the sun in archived images of a site, fits and stores the
calibration (a Prefect flow). ``calibrate-uncertainty`` runs the Monte Carlo experiment of
section 3.6.3 on Dask and writes its figures under ``--out`` (default ``out/calibration-
uncertainty`` in the working directory, never into the source tree).
"""

from __future__ import annotations

from enum import Enum, StrEnum
from pathlib import Path
from typing import Annotated

import typer

from skycast.errors import BadInputError
from skycast.flows.cli_common import (
    JsonOption,
    check_archive_url,
    check_date,
    check_safe_id,
    check_window,
    config_callback,
    emit_json,
    flow_failures,
    json_text,
    parse_floats,
    stdout_console,
)
from skycast.geometry.projections import projection_names

ProjectionChoice = Enum("ProjectionChoice", {p: p for p in projection_names()}, type=str)
"""The ``--projection`` choices: the lens projections of eq. 3.8a-e."""


class Select(StrEnum):
    """Model stage choice: forward selection by BIC, or always the last stage (the seed)."""

    bic = "bic"
    full = "full"


SelectOption = Annotated[Select, typer.Option(
    case_sensitive=False, help="Model stage choice: bic (forward selection) or full")]
DEFAULT_UNCERTAINTY_OUT = Path("out") / "calibration-uncertainty"


def run_calibrate_track(track: Path, site: Path, *, projection: str, image_size: tuple[int, int],
                        mirrored: bool = False, select: str = "bic", stages: int = 3,
                        reject_outliers: float | None = 5.0, fov_deg: float = 90.0,
                        center_xy_px: tuple[float, float] | None = None,
                        radius_px: float | None = None) -> dict:
    """Read the track and site, fit, return the contract's JSON mapping.

    Raises
    ------
    BadInputError
        Naming the track file for problems of the track (too few, repeated or motionless
        points, an arc the camera model cannot fit) and the site file for the site.
    """
    import numpy as np

    from skycast.camera.calibrate import calibrate
    from skycast.camera.solar import sun_position
    from skycast.storage.calibrations import check_sun_track, read_sun_track
    from skycast.storage.configs import load_config

    site_cfg = load_config(site, "site")
    df = check_sun_track(read_sun_track(track), str(track))
    zen, az = sun_position(df["time_utc"], site_cfg.latitude, site_cfg.longitude,
                           site_cfg.altitude_m)
    up = np.asarray(zen) < 90.0
    if not up.any():
        raise BadInputError(str(track), f"the sun is below the horizon at every one of the "
                            f"{len(df)} track times at site {site_cfg.id} (latitude "
                            f"{site_cfg.latitude:g}, longitude {site_cfg.longitude:g}): check "
                            "the times are UTC and the site is the camera's")
    try:
        res = calibrate(df["x_px"].to_numpy(), df["y_px"].to_numpy(), zen, az,
                        projection=projection, image_size=image_size, mirrored=mirrored,
                        select=select, stages=stages, reject_outliers=reject_outliers,
                        fov_deg=fov_deg, center_xy_px=center_xy_px, radius_px=radius_px)
    except BadInputError as exc:  # the science names "sun track" or an argument: name the file
        where = str(track) if exc.source == "sun track" else f"{track} ({exc.source})"
        raise BadInputError(where, exc.reason) from None
    out = res.to_dict()
    out["site"] = site_cfg.id
    out["track"] = str(track)
    return out


ConfigFile = dict(exists=True, dir_okay=False, readable=True)


def calibrate_track(
    track: Annotated[Path, typer.Argument(help="CSV with columns time_utc,x_px,y_px",
                                          **ConfigFile)],
    site: Annotated[Path, typer.Option(
        "--site", help="Site YAML (id, latitude, longitude, altitude), or the id of a shipped "
        "site (wahrsis-ntu, stanford-skippd)", callback=config_callback("sites", "--site"))],
    image_size: Annotated[tuple[int, int], typer.Option(
        "--image-size", min=8, help="Image width and height [px]")],
    projection: Annotated[ProjectionChoice, typer.Option(
        case_sensitive=False, help="Lens projection (eq. 3.8)")] = ProjectionChoice("equisolid"),
    mirrored: Annotated[bool, typer.Option("--mirrored", help="Mirror image (dome mirror)")]
    = False,
    as_json: JsonOption = False,
    select: SelectOption = Select.bic,
    stages: Annotated[int, typer.Option(min=1, max=3, help="LM stages 1..3 (sec. 3.5.2)")] = 3,
    reject_outliers: Annotated[float, typer.Option(
        min=0, help="Leave out points beyond this many robust sigmas after stage 1 (0: keep "
                    "all)")] = 5.0,
    fov_deg: Annotated[float, typer.Option(min=1, max=180,
                                           help="Largest camera field angle [deg]")] = 90.0,
) -> None:
    """Fit the camera model to a sun track and report the parameters and errors."""
    out = run_calibrate_track(track, site, projection=projection.value,
                              image_size=tuple(image_size), mirrored=mirrored,
                              select=select.value, stages=stages,
                              reject_outliers=reject_outliers or None, fov_deg=fov_deg)
    if as_json:
        emit_json(out)
        return
    from rich.table import Table

    tab = Table(title=f"calibration of {track} (stage {out['stage']})")
    tab.add_column("quantity")
    tab.add_column("value", justify="right")
    for key in ("n_points", "n_used", "rmse_px", "mae_px", "std_px", "alpha_x_px", "alpha_y_px",
                "skew", "x0_px", "y0_px", "tilt_deg", "tilt_azimuth_deg", "rotation_deg"):
        v = out[key]
        tab.add_row(key, f"{v:.4f}" if isinstance(v, float) else str(v))
    stdout_console().print(tab)


def calibrate_cmd(
    archive: Annotated[str, typer.Option("--archive", "-a", help="Archive path or URL",
                                         callback=lambda v: check_archive_url(v, "--archive"))],
    site: Annotated[str, typer.Option("--site", help="Site id",
                                      callback=lambda v: check_safe_id(v, "--site"))],
    start: Annotated[str, typer.Option("--start", help="First day (UTC, YYYY-MM-DD)",
                                       callback=lambda v: check_date(v, "--start"))],
    end: Annotated[str, typer.Option("--end", help="Last day (UTC, YYYY-MM-DD)",
                                     callback=lambda v: check_date(v, "--end"))],
    instrument: Annotated[str | None, typer.Option(
        help="Instrument id (default: the only one of the site)",
        callback=lambda v: check_safe_id(v, "--instrument"))] = None,
    configs: Annotated[Path | None, typer.Option(
        help="Config folder with sites/ and instruments/ (default: the packaged configs)",
        exists=True, file_okay=False)] = None,
    as_json: JsonOption = False,
) -> None:
    """Detect the sun in archived images, fit the camera model and store the calibration."""
    check_window(start, end)
    from skycast.flows.checks import require_instruments

    # the site, and the named instrument's images in the window (else the flow takes all)
    require_instruments(archive, site, [instrument] if instrument else [], start, end,
                        days=True, every=False)
    from skycast.flows.calibrate import calibrate_site_flow

    with flow_failures("calibration flow", "nothing was stored"):
        out = calibrate_site_flow(archive=archive, site=site, start=start, end=end,
                                  instrument=instrument,
                                  configs=str(configs) if configs else None)
    if as_json:
        emit_json(out)
        return
    console = stdout_console()
    console.print(f"stored calibration {out['calibration_id']}: rmse {out['rmse_px']:.3f} px "
                  f"over {out['n_points']} sun positions (stage {out['stage']}, "
                  f"{out['n_off_track']} off the track)", highlight=False)
    if out.get("drift"):
        console.print(f"drift check: {json_text(out['drift'])}", highlight=False)


def calibrate_uncertainty(
    sigmas: Annotated[str, typer.Option(help="Comma-separated noise levels [px]")]
    = "0,0.5,0.75,1,2,3,4,5.2,6,8,10",
    trials: Annotated[int, typer.Option(min=1, help="Trials per noise level")] = 1000,
    out: Annotated[Path, typer.Option(help="Folder for the JSON summary and the figures",
                                      file_okay=False)] = DEFAULT_UNCERTAINTY_OUT,
    seed: Annotated[int, typer.Option(help="Random seed")] = 2014,
    select: SelectOption = Select.bic,
    dask_address: Annotated[str | None, typer.Option(help="Existing Dask scheduler")] = None,
    workers: Annotated[int | None, typer.Option(min=1, help="Local Dask workers")] = None,
    as_json: JsonOption = False,
) -> None:
    """Monte Carlo uncertainty of the calibration (seed sec. 3.6.3, figures 3.4 and 3.5)."""
    sig = parse_floats(sigmas, "--sigmas", minimum=0.0)
    from skycast.flows.calibrate import run_monte_carlo

    with flow_failures("Monte Carlo flow", f"rerun it; figures go to {out}"):
        summ = run_monte_carlo(sig, n_trials=trials, seed=seed, select=select.value,
                               out_dir=str(out), dask_address=dask_address, n_workers=workers)
    rows = [{"sigma_px": s["sigma_px"], "mean_true_rmse_px": s["true_rmse_px"]["mean"],
             "p5": s["true_rmse_px"]["p5"], "p95": s["true_rmse_px"]["p95"]} for s in summ]
    if as_json:
        emit_json({"out": str(out), "rows": rows})
        return
    from rich.table import Table

    tab = Table(title=f"true pixel RMSE over {trials} trials per noise level ({out})")
    for col in ("sigma [px]", "mean [px]", "p5 [px]", "p95 [px]"):
        tab.add_column(col, justify="right")
    for r in rows:
        tab.add_row(*(f"{r[k]:.3f}" for k in ("sigma_px", "mean_true_rmse_px", "p5", "p95")))
    stdout_console().print(tab)


def register(app: typer.Typer) -> None:
    """Add the calibration commands to the ``skycast`` application."""
    app.command("calibrate-track")(calibrate_track)
    app.command("calibrate")(calibrate_cmd)
    app.command("calibrate-uncertainty")(calibrate_uncertainty)
