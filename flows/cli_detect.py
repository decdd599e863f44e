"""``skycast detect``, ``skycast detect-folder`` and ``skycast detect-train`` (seed section 4.2).

- ``detect``: cloud classes of archived images into the archive's ``cloud_class/<instrument>``
  product, optionally (re)building the clear-sky library from a window of days first.
- ``detect-folder``: a folder of plain 8-bit sky images (any camera, no site, no times) to one
  8-bit class PNG per image (0 clear, 1 thin, 2 thick, 255 not sky), named by the image's stem.
- ``detect-train``: retrain a learned classifier (``--kind colour`` or ``hdr``) on
  synthetic-twin truth.

Errors and exit codes are the root command's (:mod:`skycast.flows.cli_common`): 1 for bad
input data or archives (one line naming the file and the problem), 2 for usage errors (an
unknown method lists the valid names). With ``--json`` only the JSON object goes to stdout
(NaN as null); progress and messages go to stderr.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from skycast.flows.cli_common import (
    JsonOption,
    check_archive_url,
    check_date,
    emit_json,
    flow_failures,
    quiet,
    stderr_console,
    usage_error,
)


def _check_method(method: str | None, option: str = "--method", *, auto: bool = False):
    """A registered method name (or ``auto``), else a usage error listing the valid ones."""
    from skycast.detect.interface import METHODS

    if method is None or (auto and method == "auto"):
        return method
    if method.strip().lower() not in METHODS:
        valid = (["auto"] if auto else []) + METHODS.names()
        raise usage_error(option, f"unknown method {method!r}; valid names: "
                          f"{', '.join(valid)}")
    return method.strip().lower()


def _note(text: str) -> None:
    if not quiet():
        stderr_console().print(text, highlight=False)


def detect_cmd(
    archive: str = typer.Option(..., "--archive", "-a", help="Archive path or fsspec URL"),
    site: str = typer.Option(..., "--site", help="Site id"),
    instrument: list[str] = typer.Option(None, "--instrument",
                                         help="Instrument id (repeat; default: all of the "
                                         "site)"),
    start: str = typer.Option(None, "--start", help="First UTC day (YYYY-MM-DD)"),
    end: str = typer.Option(None, "--end", help="Last UTC day (YYYY-MM-DD)"),
    method: str = typer.Option("auto", "--method",
                               help="auto (csl with a library and calibration, else hyta), "
                               "csl, learned, learned_hdr, hyta, rbr, nrbr, saturation"),
    csl_days: str = typer.Option(None, "--csl-days",
                                 help="Build / refresh the clear-sky library from the clear "
                                 "images of START..END first (a nightly run passes "
                                 "yesterday)"),
    overwrite: bool = typer.Option(False, help="Re-detect images the product marks as done"),
    engine: str = typer.Option("local", help="local (this process) or prefect (flow + Dask)"),
    dask_address: str = typer.Option(None, help="Existing Dask scheduler (prefect engine)"),
    workers: int = typer.Option(None, help="Local Dask workers (prefect engine)"),
    as_json: JsonOption = False,
) -> None:
    """Detect clouds in archived images (product cloud_class/<instrument>)."""
    from skycast.errors import BadInputError
    from skycast.flows.runtime import configure_prefect

    check_archive_url(archive)
    check_date(start, "--start")
    check_date(end, "--end")
    method = _check_method(method, auto=True)
    if engine not in ("local", "prefect"):
        raise usage_error("--engine", f"{engine!r}: use local or prefect")
    configure_prefect()
    from skycast.storage.archive import Archive

    arc = Archive(archive, "r")
    if site not in arc.sites():
        raise BadInputError(archive, f"no site {site!r} (sites: {arc.sites()})")
    insts = list(instrument) if instrument else arc.instruments(site)
    results = []
    for inst in insts:
        if engine == "prefect":
            from skycast.flows.detect import run_detect

            with flow_failures("detect flow", "finished images are kept; rerun to resume"):
                r = run_detect(archive, site, inst, start, end, method=method,
                               csl_days=csl_days, overwrite=overwrite,
                               dask_address=dask_address, workers=workers)
        else:
            from skycast.flows.cli_common import progress as progress_bar
            from skycast.flows.detect import run_detect_local

            with progress_bar() as bar:
                job = bar.add_task(f"detecting {site}/{inst} (image blocks)", total=None)
                r = run_detect_local(archive, site, inst, start, end, method=method,
                                     csl_days=csl_days, overwrite=overwrite,
                                     on_block=lambda done, total, j=job: bar.update(
                                         j, completed=done, total=total))
        _note(f"{site}/{inst}: {r['written']} images, method {r['method']}, "
              f"{r['images_per_s']} images/s")
        results.append(r)
    out = {"archive": archive, "results": results}
    if as_json:
        emit_json(out)
    else:
        typer.echo(json.dumps(out, indent=1, default=str))


def detect_folder_cmd(
    images: Path = typer.Argument(..., help="Folder of JPEG / PNG sky images"),
    out: Path = typer.Option(..., "--out", help="Folder for the class PNGs (STEM.png)"),
    method: str = typer.Option(None, "--method",
                               help="Detection method (default: hyta; no calibration or solar "
                               "geometry needed): hyta, learned, rbr, nrbr, saturation"),
    sky_mask: Path = typer.Option(None, "--sky-mask",
                                  help="PNG of the images' size, non-zero = sky (default: "
                                  "found from each image)"),
    skip_bad: bool = typer.Option(False, "--skip-bad",
                                  help="Skip unreadable / 16-bit / greyscale / tiny images "
                                  "and list them with the reason"),
    preview: Path = typer.Option(None, "--preview", file_okay=False,
                                 help="Also write STEM.jpg overlays (the image with its "
                                 "classes laid over it) into this folder"),
    as_json: JsonOption = False,
) -> None:
    """Cloud masks for a folder of sky images from any camera: one palette PNG per image
    (same size, named after the image's stem) whose pixel values are the class codes 0 clear,
    1 thin, 2 thick, 255 not sky, coloured blue / pale / white / black in a viewer."""
    from skycast.flows.cli_common import progress as progress_bar
    from skycast.tasks.detect import detect_folder

    method = _check_method(method)
    with progress_bar() as bar:
        job = bar.add_task("detecting clouds", total=None)
        res = detect_folder(str(images), str(out), method=method,
                            sky_mask=str(sky_mask) if sky_mask else None, skip_bad=skip_bad,
                            on_start=lambda n: bar.update(job, total=n),
                            on_image=lambda rec: bar.advance(job),
                            preview_dir=str(preview) if preview else None)
    for s in res["skipped"]:
        stderr_console().print(f"skipped {s['file']}: {s['reason']}", highlight=False)
    if as_json:
        emit_json(res)
    else:
        _note(f"{res['written']} masks written to {out} ({res['method']}, {res['seconds']} s);"
              f" {len(res['skipped'])} skipped")


def detect_train_cmd(
    out: Path = typer.Option(..., "--out", help="Model text file to write (sidecar .json "
                             "beside it); the shipped ones are "
                             "skycast/detect/models/learned_twin.txt (--kind colour) and "
                             "learned_hdr_twin.txt (--kind hdr)"),
    kind: str = typer.Option("colour", "--kind", help="colour: 8-bit colour model of method "
                             "'learned'; hdr: HDR radiance and geometry model of method "
                             "'learned_hdr'"),
    frames: int | None = typer.Option(None, help="Twin frames to render (default 60 for "
                                      "colour, 200 for hdr)"),
    size: int = typer.Option(320, help="Frame size [px] (colour)"),
    seed: int = typer.Option(1, help="Random seed"),
    as_json: JsonOption = False,
) -> None:
    """Retrain a learned cloud classifier on synthetic-twin truth (redistributable)."""
    import time

    from skycast.storage.models import write_model

    if kind not in ("colour", "hdr"):
        raise usage_error("--kind", f"unknown model kind {kind!r}; valid: colour, hdr")
    t0 = time.perf_counter()
    if kind == "hdr":
        from skycast.detect.training_hdr import train_hdr_twin_model

        booster, meta = train_hdr_twin_model(n_frames=frames or 200, seed=seed)
    else:
        from skycast.detect.training import train_twin_model

        booster, meta = train_twin_model(n_frames=frames or 60, size_px=size, seed=seed)
    write_model(out, booster.model_to_string(), meta)
    res = {"model": str(out), "kind": kind, "seconds": round(time.perf_counter() - t0, 1),
           "training": meta["training"]}
    if as_json:
        emit_json(res)
    else:
        typer.echo(json.dumps(res, indent=1))


def register(app: typer.Typer) -> None:
    """Add the detect commands to the ``skycast`` application."""
    app.command("detect")(detect_cmd)
    app.command("detect-folder")(detect_folder_cmd)
    app.command("detect-train")(detect_train_cmd)
