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
    check_day_range,
    check_window,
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
                               help="auto (csl with a library and calibration, else "
                               "adaptive), csl, adaptive, learned, learned_hdr, hyta, rbr, "
                               "nrbr, saturation"),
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
    from skycast.flows.runtime import configure_prefect

    check_archive_url(archive)
    check_date(start, "--start")
    check_date(end, "--end")
    check_window(start, end)
    check_day_range(csl_days, "--csl-days")
    method = _check_method(method, auto=True)
    if engine not in ("local", "prefect"):
        raise usage_error("--engine", f"{engine!r}: use local or prefect")
    if engine == "local" and (dask_address or workers):
        raise usage_error("--engine", "--dask-address and --workers need --engine prefect")
    configure_prefect()
    from skycast.flows.checks import require_instruments

    # a window without images is refused before anything is written (every named instrument;
    # of all the site's, those with images in it, at least one)
    _, insts = require_instruments(archive, site, instrument, start, end, days=True)
    results = []
    for inst in insts:
        if engine == "prefect":
            from skycast.flows.detect import run_detect

            with flow_failures("detect flow", "nothing was stored; run again with -v for the "
                               "traceback"):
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
                               help="Detection method (default: auto = adaptive for 8-bit "
                               "images; no calibration or solar geometry needed): auto, "
                               "adaptive, hyta, learned, rbr, nrbr, saturation"),
    sky_mask: Path = typer.Option(None, "--sky-mask",
                                  help="PNG of the images' size, non-zero = sky (default: "
                                  "found from each image)"),
    skip_bad: bool = typer.Option(False, "--skip-bad",
                                  help="Skip unreadable / 16-bit / greyscale / tiny images "
                                  "and list them with the reason"),
    preview: Path = typer.Option(None, "--preview", file_okay=False,
                                 help="Also write STEM.jpg overlays (the image with its "
                                 "classes laid over it) into this folder"),
    model: Path = typer.Option(None, "--model",
                               help="Model file for --method learned (default: the shipped "
                               "twin-trained one; e.g. one from `detect-train --sources`)"),
    as_json: JsonOption = False,
) -> None:
    """Cloud masks for a folder of sky images from any camera: one palette PNG per image
    (same size, named after the image's stem) whose pixel values are the class codes 0 clear,
    1 thin, 2 thick, 255 not sky, coloured blue / pale / white / black in a viewer."""
    from skycast.errors import UsagePathError
    from skycast.flows.cli_common import progress as progress_bar
    from skycast.tasks.detect_folder import detect_folder

    method = _check_method(method)
    if not images.is_dir():
        raise UsagePathError(f"{images}: the image folder does not exist"
                             if not images.exists() else f"{images}: is a file; give a folder")
    if out.exists() and not out.is_dir():
        raise UsagePathError(f"{out}: --out is a file; give a folder (created if missing)")
    if preview is not None and preview.exists() and not preview.is_dir():
        raise UsagePathError(f"{preview}: --preview is a file; give a folder")
    for opt, p in (("--model", model), ("--sky-mask", sky_mask)):
        if p is not None and not p.is_file():
            raise UsagePathError(f"{p}: {opt} " + ("is a folder; give a file" if p.is_dir()
                                                   else "does not exist"))
    with progress_bar() as bar:
        job = bar.add_task("detecting clouds", total=None)
        res = detect_folder(str(images), str(out), method=method,
                            sky_mask=str(sky_mask) if sky_mask else None, skip_bad=skip_bad,
                            on_start=lambda n: bar.update(job, total=n),
                            on_image=lambda rec: bar.advance(job),
                            preview_dir=str(preview) if preview else None,
                            model=str(model) if model else None)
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
    sources: str = typer.Option(None, "--sources",
                                help="Train the colour model on these sources instead of the "
                                "twin alone: any of twin, swimseg, swimcat (comma-separated). "
                                "A model trained on swimseg / swimcat is CC BY-NC 4.0: it is "
                                "written where --out says, never into the package"),
    data: Path = typer.Option(None, "--data",
                              help="Folder holding cloud-labels/swimseg and "
                              "cloud-labels/swimcat (with --sources)"),
    as_json: JsonOption = False,
) -> None:
    """Retrain a learned cloud classifier on synthetic-twin truth (redistributable), or on
    several sources (--sources twin,swimseg,swimcat --data DIR)."""
    import time

    from skycast.storage.models import write_model

    if kind not in ("colour", "hdr"):
        raise usage_error("--kind", f"unknown model kind {kind!r}; valid: colour, hdr")
    from skycast.flows.checks import check_out_file

    check_out_file(out)  # before the training, not after it
    t0 = time.perf_counter()
    if sources:
        booster, meta = _train_sources(sources, data, out, frames=frames, seed=seed)
        write_model(out, booster.model_to_string(), meta)
        res = {"model": str(out), "kind": "colour", "sources": meta["training"]["sources"],
               "licence": meta["licence"], "seconds": round(time.perf_counter() - t0, 1)}
        if as_json:
            emit_json(res)
        else:
            typer.echo(json.dumps(res, indent=1))
        return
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


def _train_sources(sources: str, data: Path | None, out: Path, *, frames: int | None,
                   seed: int):
    """Read the named sources and train the multi-source model (``detect-train --sources``)."""
    from skycast.detect.training_multi import NC_SOURCES, train_multi_source

    names = [s.strip().lower() for s in sources.split(",") if s.strip()]
    bad = [n for n in names if n not in ("twin", "swimseg", "swimcat")]
    if bad or not names:
        raise usage_error("--sources", f"unknown source(s) {bad or sources!r}; valid: twin, "
                          "swimseg, swimcat")
    if NC_SOURCES & set(names):
        if data is None:
            raise usage_error("--data", "needed with --sources swimseg / swimcat (the folder "
                              "holding cloud-labels/)")
        if not Path(data).is_dir():
            raise usage_error("--data", f"{data}: "
                              + ("is a file" if Path(data).exists() else "does not exist")
                              + "; give the folder holding cloud-labels/swimseg and "
                              "cloud-labels/swimcat")
        pkg = Path(__file__).resolve().parents[1] / "skycast"
        if pkg in Path(out).resolve().parents:
            raise usage_error("--out", f"{out}: a model trained on SWIMSEG / SWIMCAT (CC BY-NC "
                              "4.0) must not be written into the BSD package; write it "
                              "elsewhere")
    items: dict = {}
    for n in names:
        items[n] = _source_items(n, data, frames=frames or 40, seed=seed)
        _note(f"{n}: {len(items[n])} labelled images")
    return train_multi_source(items, seed=seed)


def _source_items(name: str, data: Path | None, *, frames: int, seed: int) -> list:
    """(image, truth codes) of one training source (codes of skycast.detect.transfer)."""
    import numpy as np

    from skycast.detect.transfer import CLOUD_ANY, swimcat_truth

    if name == "twin":
        from skycast.detect.training import twin_frames

        return [(img, cls) for img, cls, _ in twin_frames(frames, seed=seed, size_px=320)]
    from skycast.storage.labels import read_swimcat, read_swimseg

    root = Path(data) / "cloud-labels" / name
    if name == "swimseg":
        return [(it.image, np.where(it.mask == 1, CLOUD_ANY, np.where(it.mask == 0, 0, 255))
                 .astype(np.uint8)) for it in read_swimseg(root)]
    return [(it.image, swimcat_truth(it.label, it.image.shape[:2]))
            for it in read_swimcat(root) if it.label != "B-pattern"]


def register(app: typer.Typer) -> None:
    """Add the detect commands to the ``skycast`` application."""
    app.command("detect")(detect_cmd)
    app.command("detect-folder")(detect_folder_cmd)
    app.command("detect-train")(detect_train_cmd)
