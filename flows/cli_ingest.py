"""``skycast ingest images``, ``skycast ingest sensors`` and ``skycast info``.

Two engines (``--engine``): ``local`` (default) runs in this process with a progress bar on
stderr; ``prefect`` runs the Prefect flows of :mod:`skycast.flows.ingest` (images: one task per
capture on a local Dask cluster or ``--dask-address``). Both write the same archive and resume
from its ledger. Errors, ``-v/-q`` and ``--json`` follow :mod:`skycast.flows.cli_common`.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_common import flow_failures
from skycast.flows.cli_options import (
    Engine,
    EngineOption,
    JsonOption,
    check_archive_url,
    check_safe_id,
    check_timezone,
    config_callback,
)
from skycast.flows.cli_output import emit_json, progress, stdout_console

ingest_app = typer.Typer(help="Ingest sky images and ground-sensor files into an archive.",
                         no_args_is_help=True)


def _sensor_formats() -> list[str]:
    from skycast.storage.readers import formats

    return ["auto", *formats()]


SensorFormat = Enum("SensorFormat", {n.replace("-", "_"): n for n in _sensor_formats()},
                    type=str)
"""The ``--format`` choices: ``auto`` and every registered sensor reader."""

ArchiveOption = Annotated[str, typer.Option(
    "--archive", "-a", callback=lambda v: check_archive_url(v, "--archive"),
    help="Archive path or fsspec URL (s3:// needs the extra skycast\\[s3], gs:// skycast\\[gcs])")]
ConfigFile = dict(exists=True, dir_okay=False, readable=True)


@ingest_app.command("images")
def ingest_images(
    source: Annotated[Path, typer.Argument(exists=True, help="Folder (searched recursively) "
                                                             "or image file")],
    archive: ArchiveOption,
    site_config: Annotated[Path, typer.Option(
        "--site-config", help="Site YAML, or the id of a shipped site (wahrsis-ntu)",
        callback=config_callback("sites", "--site-config"))],
    instrument_config: Annotated[Path, typer.Option(
        "--instrument-config", help="Instrument YAML, or the id of a shipped instrument "
        "(wahrsis3, wahrsis4)", callback=config_callback("instruments", "--instrument-config"))],
    reduce: Annotated[int, typer.Option(min=1, help="Integer down-scaling of stored images")] = 1,
    skip_bad: Annotated[bool, typer.Option(
        "--skip-bad", help="Quarantine bad inputs (with the reason) and go on")] = False,
    overwrite: Annotated[bool, typer.Option(help="Rewrite captures the ledger marks as done")]
    = False,
    engine: EngineOption = Engine.local,
    dask_address: Annotated[str | None, typer.Option(
        "--dask-address", help="Existing Dask scheduler, tcp://host:8786 (prefect engine)")]
    = None,
    workers: Annotated[int | None, typer.Option(min=1, help="Local Dask workers (prefect "
                                                            "engine)")] = None,
    worker_memory: Annotated[str, typer.Option(help="Memory limit per local Dask worker")]
    = "4GB",
    as_json: JsonOption = False,
) -> None:
    """Ingest JPEG/PNG frames or exposure brackets (timestamps from names or EXIF, to UTC)."""
    from skycast.flows.runtime import configure_prefect
    from skycast.storage.configs import load_config

    configure_prefect()
    site = load_config(site_config, "site")
    inst = load_config(instrument_config, "instrument")
    if engine is Engine.prefect:
        from skycast.flows.ingest import run_ingest_images

        with flow_failures("ingest flow", "nothing of the run was stored; rerun it"):
            counts = run_ingest_images(archive, str(site_config), str(instrument_config),
                                       str(source), reduce=reduce, skip_bad=skip_bad,
                                       overwrite=overwrite, dask_address=dask_address,
                                       n_workers=workers, memory_limit=worker_memory)
    else:
        if dask_address or workers:
            raise typer.BadParameter("--dask-address and --workers need --engine prefect",
                                     param_hint="'--engine'")
        from skycast.tasks.ingest import ingest_capture, plan_images, record_results

        plan = plan_images(archive, site, inst, str(source), reduce=reduce, skip_bad=skip_bad)
        fork = plan.fork()  # one process: one share of the run serves every capture
        results = []
        with progress() as prog:
            tid = prog.add_task(f"{inst.id} captures", total=len(plan.captures))
            for cap in plan.captures:
                r = ingest_capture(archive, site.id, inst.model_dump_json(), cap, fork=fork,
                                   reduce=reduce, overwrite=overwrite)
                if r["status"] == "bad" and not skip_bad:
                    record_results(plan, [r], skip_bad=False)  # drops the run, raises
                results.append(r)
                prog.advance(tid)
        counts = {**record_results(plan, results, skip_bad=skip_bad),
                  "rejected": len(plan.rejected)}
    out = {"archive": archive, "site": site.id, "instrument": inst.id, **counts,
           "quarantined": counts["bad"] + counts["rejected"]}
    if as_json:
        emit_json(out)
        return
    stdout_console().print(f"{inst.id}: {counts['written']} written, {counts['done']} already "
                           f"done, {out['quarantined']} quarantined")


@ingest_app.command("sensors")
def ingest_sensors(
    files: Annotated[list[Path], typer.Argument(help="Sensor files", exists=True,
                                                dir_okay=False)],
    archive: ArchiveOption,
    format: Annotated[SensorFormat, typer.Option(  # noqa: A002 - the reader keyword
        "--format", "-f", case_sensitive=False, help="File format (auto: from the name and "
                                                     "first bytes)")] = SensorFormat("auto"),
    site: Annotated[str | None, typer.Option(
        callback=lambda v: check_safe_id(v, "--site"),
        help="Site id (default: the network config's site)")] = None,
    network: Annotated[str | None, typer.Option(
        callback=lambda v: check_safe_id(v, "--network"),
        help="Network id (default: the network config's id)")] = None,
    network_config: Annotated[Path | None, typer.Option(
        "--network-config", help="Sensor network YAML, or the id of a shipped one "
        "(hope-melpitz, midc, ...)", callback=config_callback("sensors", "--network-config"))]
    = None,
    site_config: Annotated[Path | None, typer.Option(
        "--site-config", help="Site YAML, or the id of a shipped site: creates the site if "
        "the archive lacks it (as ingest images does)",
        callback=config_callback("sites", "--site-config"))] = None,
    new_site: Annotated[bool, typer.Option(
        "--new-site", help="Create the site by its id alone if the archive lacks it (a site "
        "of sensors only, without a site config)")] = False,
    skip_bad: Annotated[bool, typer.Option(
        "--skip-bad", help="Mask bad values / drop bad rows, quarantine them, go on")] = False,
    window: Annotated[str | None, typer.Option(help="pv-plant window a..e (default all)")]
    = None,
    timezone: Annotated[str | None, typer.Option(
        callback=lambda v: check_timezone(v, "--timezone"),
        help="Zone of CSV timestamps without an offset (IANA name or UTC+08:00)")] = None,
    engine: EngineOption = Engine.local,
    as_json: JsonOption = False,
) -> None:
    """Ingest irradiance/power files into /<site>/sensors/<network> as (time, station)."""
    from skycast.flows.runtime import configure_prefect
    from skycast.storage.configs import load_config

    configure_prefect()
    options = {k: v for k, v in (("window", window), ("timezone", timezone)) if v is not None}
    net = load_config(network_config, "sensors") if network_config else None
    site_id = site or (net.site if net else None)
    net_id = network or (net.id if net else None)
    if site_id is None or net_id is None:
        raise typer.BadParameter("give --site and --network, or --network-config",
                                 param_hint="'--site' / '--network'")
    site_json = _site_to_create(archive, site_id, site_config, new_site)
    fmt = format.value
    if engine is Engine.prefect:
        from skycast.flows.ingest import run_ingest_sensors

        with flow_failures("ingest flow", "nothing of the run was stored; rerun it"):
            results = run_ingest_sensors(archive, [str(f) for f in files], site_id, net_id,
                                         format=fmt, skip_bad=skip_bad,
                                         network_config=str(network_config)
                                         if network_config else None, options=options,
                                         site_json=site_json)
    else:
        from skycast.tasks.ingest import ingest_sensor_files

        with progress() as prog:  # all files are one transaction: every file, or none
            tid = prog.add_task(f"{net_id} files", total=len(files))
            results = ingest_sensor_files(
                archive, site_id, net_id, [str(f) for f in files], format=fmt,
                skip_bad=skip_bad, network_json=net.model_dump_json() if net else None,
                options=options, site_json=site_json, on_file=lambda _r: prog.advance(tid))
    if as_json:
        emit_json({"archive": archive, "site": site_id, "network": net_id, "files": results})
        return
    console = stdout_console()
    for r in results:
        q = f", {r['quarantined']} quarantine notes" if r["quarantined"] else ""
        console.print(f"{Path(r['path']).name}: {r['n_time']} times x {r['n_station']} stations"
                      f" ({', '.join(r['variables'])}) -> {site_id}/{net_id}{q}")


def _site_to_create(archive: str, site_id: str, site_config: Path | None,
                    new_site: bool) -> str | None:
    """What ``ingest sensors`` may create of the site, checked before anything is written.

    A site the archive has is used as it is. A site it lacks (or an archive that does not exist
    yet) is created only when asked: ``--site-config`` (returned as JSON, stored with the site
    in the ingest's transaction) or ``--new-site`` (the id alone, a site of sensors only);
    otherwise a usage error naming ``--site`` and both ways. A ``--site-config`` of another id
    is a usage error.
    """
    from skycast.errors import UsagePathError
    from skycast.flows.cli_options import usage_error
    from skycast.storage.archive import Archive
    from skycast.storage.configs import load_config

    cfg = load_config(site_config, "site") if site_config else None
    if cfg is not None and cfg.id != site_id:
        raise usage_error("--site-config", f"{site_config} is site {cfg.id!r}, not {site_id!r}; "
                          f"give the config of site {site_id!r}")
    try:
        sites = Archive(archive, "r").sites()
    except UsagePathError:
        if "://" not in archive and Path(archive).is_file():
            raise
        sites = []  # no archive yet: ingest creates it
    if site_id in sites or new_site:
        return cfg.model_dump_json() if cfg is not None else None
    if cfg is not None:
        return cfg.model_dump_json()
    raise usage_error("--site", f"the archive {archive} has no site {site_id!r} (sites: "
                      f"{', '.join(sites) or 'none'}); create it with --site-config SITE.yaml "
                      "(its site config, or a shipped site id) or --new-site (a site of "
                      "sensors only), or check the id")


def _fmt(v) -> str:
    if v is None:
        return ""
    if hasattr(v, "isoformat"):
        return v.isoformat() + "Z"
    return str(v)


def info(
    archive: Annotated[str, typer.Argument(callback=lambda v: check_archive_url(v, "ARCHIVE"),
                                           help="Archive path or fsspec URL")],
    as_json: JsonOption = False,
) -> None:
    """A table of sites, image cubes, sensor networks, products: time ranges, counts, gaps."""
    from rich.table import Table

    from skycast.errors import BadInputError, SkycastError
    from skycast.storage.archive import Archive

    try:
        arc = Archive(archive, "r")
        rows = arc.summary()
    except KeyError as exc:
        raise BadInputError(archive, f"unreadable archive ({exc})") from None
    except (SkycastError, OSError):
        raise
    except Exception as exc:  # noqa: BLE001 - an object store's client (no credentials, ...)
        if "://" not in archive:
            raise
        raise BadInputError(archive, f"cannot open the archive ({type(exc).__name__}: "
                            f"{exc})") from None
    quarantine = [{"site": site, **q} for site in arc.sites() for q in arc.quarantined(site)]
    from skycast.storage.versions import list_versions

    versions = list_versions(arc)
    if as_json:
        emit_json({"archive": archive, "layout_version": arc.root.attrs.get("layout_version"),
                   "skycast_version": arc.root.attrs.get("skycast_version"),
                   "versions": versions,
                   "rows": [{k: _fmt(v) if hasattr(v, "isoformat") else v for k, v in r.items()}
                            for r in rows], "quarantine": quarantine})
        return
    table = Table(title=f"{archive} (layout v{arc.root.attrs.get('layout_version')}, skycast "
                        f"{arc.root.attrs.get('skycast_version')})")
    for col in ("site", "kind", "name", "start (UTC)", "end (UTC)", "count", "gaps", "detail"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(r["site"], r["kind"], r["name"], _fmt(r["start"]), _fmt(r["end"]),
                      _fmt(r["count"]), _fmt(r["gaps"]), r["detail"])
    from rich.markup import escape

    console = stdout_console()
    console.print(table)
    for q in quarantine:
        console.print(f"[yellow]quarantined[/] {escape(q['site'])}: {escape(q['source'])}: "
                      f"{escape(q['reason'])}", highlight=False)
    for v in versions:  # product versions of complete nightly runs (skycast gc)
        console.print(f"version {escape(v['version'])} ({v['written']})"
                      + (" [bold]current[/]" if v["current"] else ""), highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``ingest`` and ``info`` to the ``skycast`` app."""
    app.add_typer(ingest_app, name="ingest")
    app.command("info")(info)
