"""``skycast demo``: the main job on the embedded defaults (see flows/demo.py)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_common import flow_failures
from skycast.flows.cli_options import JsonOption, check_archive_url, usage_error
from skycast.flows.cli_output import emit_json, stderr_console, stdout_console


def demo(
    archive: Annotated[str, typer.Option(
        "--archive", "-a", callback=lambda v: check_archive_url(v, "--archive"),
        help="Archive path or fsspec URL (created if absent)")] = "archive/demo.zarr",
    data: Annotated[Path | None, typer.Option(
        "--data", help="Real data folder (default: ../shared/data if present)")] = None,
    out: Annotated[Path, typer.Option("--out", help="Report folder", file_okay=False)]
    = Path("out/demo"),
    reduce: Annotated[int, typer.Option("--reduce", min=1,
                                        help="Down-scaling of stored real images")] = 4,
    dask_address: Annotated[str | None, typer.Option(
        "--dask-address", help="Existing Dask scheduler (default: local cluster)")] = None,
    workers: Annotated[int | None, typer.Option("--workers", min=1,
                                                help="Local Dask workers")] = None,
    no_twin: Annotated[bool, typer.Option("--no-twin", help="Skip the synthetic twin stages")]
    = False,
    as_json: JsonOption = False,
) -> None:
    """Run every pipeline stage that exists on the embedded defaults and print a report."""
    from rich.table import Table

    from skycast.flows.cli_ingest import info
    from skycast.flows.demo import DEMO_DATE, DEMO_SITE, run_demo
    from skycast.storage.configs import default_data_dir
    from skycast.tasks.demo_report import write_demo_report
    from skycast.tasks.twin import SENSOR_NETWORK

    data_dir = data if data is not None else default_data_dir()
    if data_dir is not None and not Path(data_dir).is_dir():
        raise usage_error("--data", f"data folder {data_dir} does not exist")
    t0 = time.perf_counter()
    note = stderr_console() if as_json else stdout_console()
    note.print(f"skycast demo -> archive [bold]{archive}[/], report [bold]{out}[/]"
               f"{'' if data_dir else ' (no real data folder found)'}")
    kw = {"scene": None} if no_twin else {}
    with flow_failures("demo flow", "the archive keeps what finished; rerun to resume"):
        stages, sections = run_demo(archive, str(data_dir) if data_dir else None,
                                    reduce=reduce, dask_address=dask_address,
                                    n_workers=workers, work_dir=str(out), **kw)
    elapsed = time.perf_counter() - t0
    if not as_json:
        table = Table(title="demo stages")
        table.add_column("stage")
        table.add_column("result", overflow="fold")
        for name, res in stages.items():
            table.add_row(name, json.dumps(res, default=str))
        note.print(table)
        info(archive)
    out.mkdir(parents=True, exist_ok=True)
    (out / "stages.json").write_text(json.dumps({"stages": stages, "seconds": elapsed},
                                                indent=2, default=str))
    t_report = time.perf_counter()
    files = write_demo_report(archive, str(out), stages, elapsed, sections=sections,
                              series_windows={
        (DEMO_SITE, SENSOR_NETWORK): (DEMO_DATE, f"{DEMO_DATE}T23:59:59")})
    report_s = time.perf_counter() - t_report
    if as_json:
        emit_json({"archive": archive, "report": files["html"], "markdown": files["markdown"],
                   "seconds": round(elapsed, 1), "report_seconds": round(report_s, 1),
                   "figures": files["figures"], "stages": stages})
        return
    note.print(f"demo finished in {elapsed:.0f} s; report {files['html']} (self-contained) "
               f"and {files['markdown']} with {len(files['figures'])} figures, written in "
               f"{report_s:.1f} s")


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
