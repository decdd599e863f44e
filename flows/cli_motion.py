"""``skycast motion`` (archive) and ``skycast motion-folder`` (a folder of images), seed 4.3.

``motion-folder IMAGES_DIR --time-pattern P --horizons 1,2,5,10 --json`` prints one JSON object:
``horizons_min``, ``advected_agreement``, ``persistence_agreement``, ``n_pairs`` (one entry per
horizon), ``mean_cloud_fraction``, and the counts of skipped inputs (``n_unreadable``,
``n_night``, ``n_gaps``, ...). ``motion --archive A --site S --instrument I`` runs the motion
flow over archived images and stores the product ``motion/<instrument>``.
"""

from __future__ import annotations

from typing import Annotated

import typer

from skycast.flows.cli_common import (
    JsonOption,
    check_archive_url,
    check_horizons,
    check_safe_id,
    check_window,
    emit_json,
    flow_failures,
    parse_floats,
    stdout_console,
    usage_error,
)


def _method(name: str | None) -> str | None:
    """A registered motion method name, else a usage error listing the valid ones."""
    from skycast.motion.interface import get_method
    from skycast.registry import UnknownMethodError

    if name is None:
        return None
    try:
        get_method(name)
    except UnknownMethodError as exc:
        raise usage_error("--method", str(exc)) from None
    return name


def motion_folder(
    images_dir: Annotated[str, typer.Argument(help="Folder of timestamped sky JPEG/PNG images")],
    time_pattern: Annotated[str, typer.Option("--time-pattern", help="strptime pattern of the "
                                              "whole file name, e.g. %Y-%m-%d_%H_%M.jpg")],
    horizons: Annotated[str, typer.Option("--horizons", help="Horizons in minutes, comma-separated")]
    = "1,2,5,10",
    method: Annotated[str | None, typer.Option("--method", help="Motion method (registry "
                                               "name; default: the best measured)")] = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Worker processes "
                                                "(default: 2 or the cores)")] = None,
    as_json: JsonOption = False,
) -> None:
    """Advect each image's cloud mask to each horizon and score it against persistence."""
    from rich.table import Table

    from skycast.flows.cli_common import clean_json
    from skycast.tasks.motion_folder import run_motion_folder

    hz = parse_floats(horizons, "--horizons", minimum=0.0)
    if not hz or min(hz) <= 0:
        raise usage_error("--horizons", f"{horizons!r}: positive minutes expected (1,2,5,10)")
    check_horizons([60.0 * h for h in hz], "--horizons", unit_s=60.0)
    from pathlib import Path

    if not Path(images_dir).is_dir():
        raise usage_error("IMAGES_DIR", f"{images_dir}: not a folder")
    if workers is not None and workers < 1:
        raise usage_error("--workers", f"{workers}: at least 1")
    from skycast.flows.cli_common import stage_progress

    with stage_progress() as on_progress:
        out = run_motion_folder(images_dir, time_pattern, hz, method=_method(method),
                                workers=workers, on_progress=on_progress)
    if as_json:
        emit_json(out)
        return
    out = clean_json(out)

    tab = Table(title=f"{images_dir}: advected vs persistence ({out['method']})")
    for c in ("horizon (min)", "advected", "persistence", "pairs"):
        tab.add_column(c, justify="right")
    for h, a, p, n in zip(out["horizons_min"], out["advected_agreement"],
                          out["persistence_agreement"], out["n_pairs"], strict=True):
        tab.add_row(f"{h:g}", "-" if a is None else f"{a:.3f}", "-" if p is None else f"{p:.3f}",
                    str(n))
    stdout_console().print(tab)
    typer.echo(f"images {out['n_images']}, unreadable {out['n_unreadable']}, night "
               f"{out['n_night']}, gaps {out['n_gaps']}, mean cloud fraction "
               f"{_fmt_fraction(out['mean_cloud_fraction'])}")


def motion_cmd(
    archive: Annotated[str, typer.Option("--archive", help="Archive path or URL")],
    site: Annotated[str, typer.Option("--site", help="Site id")],
    instrument: Annotated[str, typer.Option("--instrument", help="Camera id")],
    start: Annotated[str | None, typer.Option(help="First time (ISO, UTC)")] = None,
    end: Annotated[str | None, typer.Option(help="Last time (ISO, UTC)")] = None,
    method: Annotated[str | None, typer.Option(help="Motion method (registry name)")] = None,
    height_m: Annotated[float | None, typer.Option("--height-m", help="Cloud height above the "
                                                   "camera in metres (default: ceilometer median)")]
    = None,
    camera: Annotated[str, typer.Option(help="Camera model: auto (the stored calibration, else "
                                        "the instrument config's nominal camera), calibration, "
                                        "nominal or truth (twin: truth-assisted)")] = "auto",
    dask_address: Annotated[str | None, typer.Option(help="Existing Dask scheduler")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print only the JSON object (the "
                                          "summary is JSON either way)")] = False,
) -> None:
    """Cloud motion vectors (u east, v north) per image over archived images."""
    check_archive_url(archive)
    check_safe_id(site, "--site")
    check_safe_id(instrument, "--instrument")
    if camera not in ("auto", "calibration", "nominal", "truth"):
        raise usage_error("--camera", f"{camera!r}: use auto, calibration, nominal or truth")
    if height_m is not None and not height_m > 0:
        raise usage_error("--height-m", f"{height_m}: must be > 0")
    method = _method(method)
    check_window(start, end)
    from skycast.flows.checks import existing_archive, require_images_in, require_instrument

    arc = existing_archive(archive)
    require_instrument(arc, site, instrument)
    require_images_in(arc, site, instrument, start, end, days=False)
    from skycast.flows.motion import run_motion

    with flow_failures("the motion flow", "nothing was stored; run again with -v for the "
                       "traceback"):
        out = run_motion(archive, site, instrument, start=start, end=end, method=method,
                         height_m=height_m, camera=camera, dask_address=dask_address)
    emit_json(out)


def register(app: typer.Typer) -> None:
    """Add ``motion`` and ``motion-folder`` to the ``skycast`` application."""
    app.command("motion")(motion_cmd)
    app.command("motion-folder")(motion_folder)


def _fmt_fraction(v) -> str:
    return "-" if v is None or v != v else f"{float(v):.3f}"
