"""``skycast reprocess`` (a backfill over sites and solar days) and ``skycast nightly serve``.

``reprocess --archive A --config C --sites S1,S2 --start D --end D [--stages ingest,detect]``
runs the nightly stages over every site and solar day in the range (inclusive); stages finished
by an earlier run with the same inputs, code version and config are skipped (checkpoints in the
archive). ``nightly serve --archive A --config C`` serves the nightly flow as a Prefect
deployment on the config's cron schedule (docs/NIGHTLY.md). ``nightly run`` is ``reprocess`` for
the scheduled day (today minus the schedule's lag).
"""

from __future__ import annotations

from typing import Annotated

import typer

from skycast.flows.cli_common import exit_partial, flow_failures
from skycast.flows.cli_options import (
    Engine,
    EngineOption,
    JsonOption,
    check_archive_url,
    check_date,
    check_safe_id,
    config_path,
    usage_error,
)
from skycast.flows.cli_output import emit_json, stdout_console

ArchiveOpt = Annotated[str, typer.Option("--archive", help="Archive path or URL (s3://, gs://)")]
ConfigOpt = Annotated[str, typer.Option(
    "--config", help="Nightly config YAML, or the id of a shipped one (example)",
    callback=lambda v: config_path(v, "nightly", "--config"))]
SitesOpt = Annotated[str | None, typer.Option("--sites", help="Comma-separated site ids "
                                              "(default: every site of the config)")]
StagesOpt = Annotated[str | None, typer.Option(
    "--stages", help="Comma-separated stages: ingest, calibrate, detect, motion, height, "
    "forecast, verify, report (default: the config's)")]
DaskOpt = Annotated[str | None, typer.Option(
    "--dask-address", help="Existing Dask scheduler, tcp://host:8786 (prefect engine)")]
ConfigsDirOpt = Annotated[str | None, typer.Option(
    "--configs", help="Folder relative config paths are read from (default: packaged)")]


def _list(value: str | None) -> list[str] | None:
    if value is None:
        return None
    items = [v.strip() for v in value.split(",") if v.strip()]
    return items or None


def _stages(value: str | None) -> list[str] | None:
    from skycast.nightly_config import STAGES

    items = _list(value)
    if items is None:
        return None
    bad = [s for s in items if s not in STAGES]
    if bad:
        raise usage_error("--stages", f"unknown stage(s) {bad}; stages: {', '.join(STAGES)}")
    return items


def _sites(value: str | None) -> list[str] | None:
    items = _list(value)
    for s in items or []:
        check_safe_id(s, "--sites")
    return items


def _run(archive: str, config: str, start: str | None, end: str | None, sites, stages,
         engine: Engine, dask_address: str | None, workers: int | None, configs: str | None,
         as_json: bool) -> None:
    check_archive_url(archive)
    if engine is Engine.local and (dask_address or workers):
        raise usage_error("--engine", "--dask-address and --workers need --engine prefect")
    if sites:  # an option value the config contradicts: a usage error, before any work
        from skycast.nightly_config import NightlyConfig
        from skycast.storage.configs import load_config

        ids = [s.id for s in load_config(config, NightlyConfig).sites]
        unknown = [s for s in sites if s not in ids]
        if unknown:
            raise usage_error("--sites", f"{', '.join(map(repr, unknown))} not in the nightly "
                              f"config {config} (sites: {', '.join(ids)})")
    from skycast.storage import rollback

    rollback.keep_checkpoints()  # finished stages are checkpoints the rerun resumes from
    if engine is Engine.prefect:
        from skycast.flows.nightly import run_nightly

        with flow_failures("the nightly flow", "run again with -v for details; finished "
                           "stages are kept and the rerun resumes"):
            out = run_nightly(archive, config, start, end, sites=sites, stages=stages,
                              configs_dir=configs, dask_address=dask_address,
                              n_workers=workers)
    else:
        from skycast.flows.nightly import run_nightly_local

        out = run_nightly_local(archive, config, start, end, sites=sites, stages=stages,
                                configs_dir=configs)
        out.pop("report", None)
    gaps = out.get("partial") or []
    if as_json:
        emit_json(out)
        exit_partial(gaps)
        return
    con = stdout_console()
    for sd in out["site_days"]:
        st = ", ".join(f"{k} {v}" for k, v in sd["stages"].items())
        con.print(f"{sd['site']} {sd['day']}: {st}", highlight=False)
    for g in gaps:
        con.print(f"NOT PRODUCED: {g['site']} {g['day']} {g['stage']}"
                  f"{' ' + g['instrument'] if g.get('instrument') else ''}: {g['reason']}",
                  highlight=False)
    exit_partial(gaps)


def reprocess(
    archive: ArchiveOpt,
    config: ConfigOpt,
    start: Annotated[str, typer.Option("--start", help="First solar day YYYY-MM-DD")],
    end: Annotated[str, typer.Option("--end", help="Last solar day YYYY-MM-DD (inclusive)")],
    sites: SitesOpt = None,
    stages: StagesOpt = None,
    engine: EngineOption = Engine.local,
    dask_address: DaskOpt = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Local Dask workers "
                                                "(prefect engine)")] = None,
    configs: ConfigsDirOpt = None,
    as_json: JsonOption = False,
) -> None:
    """Run the nightly stages over sites and solar days START..END; resumes finished work."""
    start = check_date(start, "--start")
    end = check_date(end, "--end")
    if end < start:
        raise usage_error("--end", f"reversed window: --end {end} is before --start {start}; "
                          "give --start <= --end")
    _require_data_in(archive, config, start, end, _sites(sites), _stages(stages), configs)
    _run(archive, config, start, end, _sites(sites), _stages(stages), engine, dask_address,
         workers, configs, as_json)


def _require_data_in(archive: str, config: str, start: str, end: str, sites, stages,
                     configs: str | None) -> None:
    """Without an ``ingest`` stage, the archive must hold images or sensor rows of at least one
    of the run's sites in the solar days ``start``..``end``; else a data error (exit 1) naming
    ``--start/--end`` before anything is written, as every verb with a window (README "Exit
    codes"). A day without data among days with data is a gap of that day (exit 3)."""
    import numpy as np
    import pandas as pd

    from skycast.errors import SkycastError, UsagePathError
    from skycast.flows.checks import empty_window
    from skycast.nightly_config import NightlyConfig, solar_day_window
    from skycast.storage.archive import Archive
    from skycast.storage.configs import load_config

    try:
        cfg = load_config(config, NightlyConfig)
        arc = Archive(archive, "r")
    except (SkycastError, UsagePathError):
        return  # the run names the config or the archive itself
    if "ingest" in (stages or cfg.stages):
        return  # the sources bring the days' data
    from skycast.tasks.nightly_context import site_longitude
    from skycast.times import to_naive_utc_timestamp
    chosen = [s for s in cfg.sites if not sites or s.id in sites]
    held = []
    for site in chosen:
        if site.id not in arc.sites():
            return  # the run names the site (and creates it from its site_config)
        try:
            lon = site_longitude(archive, site, configs)
        except SkycastError:
            return
        t0 = to_naive_utc_timestamp(solar_day_window(start, lon)[0]).to_datetime64()
        t1 = to_naive_utc_timestamp(solar_day_window(end, lon)[1]).to_datetime64()
        times = [np.asarray(arc.image_times(site.id, i), "datetime64[ns]")
                 for i in arc.instruments(site.id)]
        for net in arc.networks(site.id):
            try:
                times.append(np.asarray(arc.sensors(site.id, net)["time"].values,
                                        "datetime64[ns]"))
            except Exception:  # noqa: BLE001 - an unreadable table holds no usable rows
                continue
        for t in times:
            if ((t >= t0) & (t < t1)).any():
                return
        allt = np.concatenate(times) if times else np.array([], "datetime64[ns]")
        held.append(f"{site.id}: " + (f"{pd.Timestamp(allt.min()):%Y-%m-%d} to "
                                      f"{pd.Timestamp(allt.max()):%Y-%m-%d}" if allt.size
                                      else "nothing"))
    if chosen:
        ids = ", ".join(s.id for s in chosen)
        raise empty_window(arc.url, f"no data of site {ids} in {start}..{end} (the archive "
                           f"holds {'; '.join(held)}); give days with images or sensor rows, "
                           "or run the ingest stage")


nightly_app = typer.Typer(help="The nightly run: serve it on a schedule, or run it once.",
                          no_args_is_help=True)


@nightly_app.command("run")
def nightly_run(
    archive: ArchiveOpt,
    config: ConfigOpt,
    sites: SitesOpt = None,
    stages: StagesOpt = None,
    engine: EngineOption = Engine.prefect,
    dask_address: DaskOpt = None,
    workers: Annotated[int | None, typer.Option("--workers")] = None,
    configs: ConfigsDirOpt = None,
    as_json: JsonOption = False,
) -> None:
    """Run the nightly flow once for the scheduled solar day (today UTC minus lag_days)."""
    _run(archive, config, None, None, _sites(sites), _stages(stages), engine, dask_address,
         workers, configs, as_json)


def _require_server() -> None:
    """Refuse ``nightly serve`` (a usage error, exit 2) unless a Prefect server is configured
    and answers: Prefect's temporary server cannot run schedules."""
    import os

    from skycast.flows.runtime import api_answers, configured_api_url

    try:
        from typer._click.exceptions import UsageError
    except ImportError:  # pragma: no cover - older typer on the real click
        from click.exceptions import UsageError

    url, where = configured_api_url()
    start = ("start one with `prefect server start` and set PREFECT_API_URL="
             "http://127.0.0.1:4200/api (or `prefect config set PREFECT_API_URL=...`)")
    if url is None:
        raise UsageError(f"needs a Prefect server and none is configured (no "
                         f"PREFECT_API_URL in the environment or {where}); {start}; or run "
                         "one night with `skycast nightly run`")
    if not api_answers(url):
        raise UsageError(f"no Prefect server answers at {url} (from {where}); "
                         f"{start}")
    os.environ["PREFECT_API_URL"] = url  # the profile's server, whatever PREFECT_HOME is later


@nightly_app.command("serve")
def nightly_serve_cmd(
    archive: ArchiveOpt,
    config: Annotated[str, typer.Option(  # resolved after the server check
        "--config", help="Nightly config YAML, or the id of a shipped one (example)")],
    sites: SitesOpt = None,
    stages: StagesOpt = None,
    dask_address: DaskOpt = None,
    configs: ConfigsDirOpt = None,
    name: Annotated[str, typer.Option("--name", help="Deployment name")] = "skycast-nightly",
) -> None:
    """Serve the nightly flow as a Prefect deployment on the config's cron schedule.

    Needs a Prefect server (``prefect server start``, then ``PREFECT_API_URL``, e.g.
    ``http://127.0.0.1:4200/api``, in the environment or the active Prefect profile): without
    one it refuses (exit 2) before reading the config or the archive.
    """
    _require_server()
    from skycast.flows.nightly import nightly_serve
    from skycast.nightly_config import NightlyConfig
    from skycast.storage.configs import load_config

    config = config_path(config, "nightly", "--config")
    check_archive_url(archive)
    load_config(config, NightlyConfig)  # a bad config fails here, in one line
    nightly_serve(archive, config, name=name, sites=_sites(sites), stages=_stages(stages),
                  configs_dir=configs, dask_address=dask_address)


def gc_cmd(
    archive: Annotated[str, typer.Argument(help="Archive path or URL")],
    keep: Annotated[int, typer.Option("--keep", min=1, help="Newest versions kept (current "
                                      "always is)")] = 2,
    older_than_days: Annotated[float, typer.Option(
        "--older-than-days", min=0.0, help="Expire snapshots and delete unreferenced objects "
        "older than this [days]")] = 7.0,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Only list what would go")] = False,
    as_json: JsonOption = False,
) -> None:
    """List and remove old product versions, expired snapshots and unreferenced chunks."""
    from skycast.storage.archive import Archive
    from skycast.storage.versions import gc

    check_archive_url(archive, "ARCHIVE")
    Archive(archive, "r")  # an existing archive only: a mistyped path is an error, not a new one
    out = gc(Archive(archive, "a"), keep=keep, older_than_days=older_than_days,
             dry_run=dry_run)
    if as_json:
        emit_json(out)
        return
    con = stdout_console()
    verb = "would remove" if dry_run else "removed"
    con.print(f"{verb} {len(out['removed_versions'])} version(s): "
              f"{', '.join(out['removed_versions']) or '-'}; kept "
              f"{', '.join(out['kept_versions']) or '-'}", highlight=False)
    con.print(f"{out['expired_snapshots']} snapshot(s) expired, {out['deleted_chunks']} "
              f"chunk(s) / {out['deleted_bytes']} bytes {verb}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``reprocess``, ``nightly run|serve`` and ``gc`` to the ``skycast`` application."""
    app.command("reprocess")(reprocess)
    app.add_typer(nightly_app, name="nightly")
    app.command("gc")(gc_cmd)
