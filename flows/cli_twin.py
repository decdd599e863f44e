"""``skycast twin``: generate synthetic sky-twin archives with ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_common import flow_failures
from skycast.flows.cli_options import (
    Engine,
    EngineOption,
    JsonOption,
    check_archive_url,
    check_date,
    config_callback,
)
from skycast.flows.cli_output import emit_json, quiet, stderr_console, stdout_console

app = typer.Typer(help="Synthetic sky twin with ground truth (docs/TWIN.md).",
                  no_args_is_help=True)


def register(root: typer.Typer) -> None:
    """Add ``skycast twin ...`` to the root command line."""
    root.add_typer(app, name="twin")


@app.command("generate")
def generate(
    scene: Annotated[Path, typer.Argument(
        help="Scene YAML, or the id of a shipped scene (demo, clear, cumulus, ...; "
             "`skycast examples list`)", callback=config_callback("twin", "SCENE"))],
    start: Annotated[str, typer.Option("--start", help="First UTC day, YYYY-MM-DD",
                                       callback=lambda v: check_date(v, "--start"))],
    out: Annotated[str, typer.Option("--out", help="Archive path or fsspec URL (created if "
                                     "absent); for a characterisation scene the lab folder",
                                     callback=lambda v: check_archive_url(v, "--out"))],
    days: Annotated[int, typer.Option("--days", min=1, help="Number of days")] = 1,
    engine: EngineOption = Engine.prefect,
    dask_address: Annotated[str | None, typer.Option(
        "--dask-address", help="Existing Dask scheduler, e.g. tcp://host:8786 (prefect "
                               "engine)")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Local Dask workers (default: cores; prefect engine)")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Re-render images already "
                                            "done")] = False,
    as_json: JsonOption = False,
) -> None:
    """Render a scene's cameras, truth and sensor records into an archive.

    A ``kind: characterisation`` scene (configs/twin/characterise.yaml) writes its dark, flat,
    linearity, HDR, stray-light, colour and sky stacks as lab folders of 16-bit PNG frames into
    ``--out`` instead, with the planted truth (docs/CHARACTERISATION.md; its times are in the
    scene, ``--start`` is not used).
    """
    from skycast.tasks.twin import scene_path_checked
    from skycast.tasks.twin_lab import generate_lab, is_lab_scene_file

    path = scene_path_checked(str(scene))
    if is_lab_scene_file(path):
        res = generate_lab(path, out)
        if as_json:
            emit_json(res)
            return
        stdout_console().print(f"{out}: {res['frames']} lab frames of scene {res['scene']} "
                               f"({res['seconds']} s): {res['stacks']}", highlight=False)
        return
    from skycast.errors import BadInputError
    from skycast.tasks.twin import load_scene, scene_times

    sc = load_scene(path)
    if len(scene_times(sc, start, days)) == 0:  # checked before the archive is opened
        raise BadInputError(str(scene), f"no daylight: the sun stays below "
                            f"min_sun_elevation_deg {sc.min_sun_elevation_deg:g} deg in the "
                            f"scene's window ({sc.start_hour_utc:g} h UTC + {sc.hours:g} h) "
                            f"on {days} day(s) from {start} at latitude {sc.site.latitude:g}, "
                            f"longitude {sc.site.longitude:g}; move start_hour_utc to the "
                            "site's daytime")
    if engine is Engine.local:
        if dask_address or workers:
            raise typer.BadParameter("--dask-address and --workers need --engine prefect",
                                     param_hint="'--engine'")
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        from skycast.flows.twin import run_twin_generate_local

        with Progress("[progress.description]{task.description}", BarColumn(),
                      MofNCompleteColumn(), TimeElapsedColumn(), console=stderr_console(),
                      disable=quiet()) as bar:
            job = bar.add_task("rendering blocks", total=None)
            res = run_twin_generate_local(
                path, out, start, days, overwrite=overwrite,
                on_block=lambda done, total: bar.update(job, completed=done, total=total))
    else:
        from skycast.flows.twin import run_twin_generate

        with flow_failures("twin flow", "nothing of the run was stored; rerun it"):
            res = run_twin_generate(path, out, start, days, dask_address=dask_address,
                                    workers=workers, overwrite=overwrite)
    result = {"archive": out, **res}
    if as_json:
        emit_json(result)
        return
    stdout_console().print(
        f"{out}: {res['times']} times, {res['images_written']} images written in "
        f"{res['blocks']} blocks, {res['sensor_times']} sensor times ({res['seconds']} s)",
        highlight=False)
