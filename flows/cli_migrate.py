"""``skycast migrate ARCHIVE``: bring an archive of layout version 1 to layout 2 (icechunk).

In place for a local archive (the old one is kept as ``ARCHIVE.v1`` unless ``--no-backup``),
or into ``--out`` (required for archives on object stores). Every copied value is compared with
the source before the switch; the source is only read (``skycast.storage.migrate``).
"""

from __future__ import annotations

import json

import typer
from rich.console import Console

from skycast.errors import SkycastError

err_console = Console(stderr=True, soft_wrap=True)


def migrate(
    archive: str = typer.Argument(..., help="Archive of layout version 1 (path or fsspec URL)"),
    out: str | None = typer.Option(None, "--out", help="Write the layout-2 archive here "
                                   "instead of in place"),
    backup: bool = typer.Option(True, "--backup/--no-backup",
                                help="Keep the old archive as ARCHIVE.v1 (in-place only)"),
    as_json: bool = typer.Option(False, "--json", help="Print only a JSON object"),
) -> None:
    """Migrate an archive of layout version 1 to layout version 2 (docs/ARCHIVE.md)."""
    from pathlib import Path

    from skycast.storage.migrate import migrate_v1

    local = archive.removeprefix("file://")
    if "://" not in local and not Path(local).exists():
        typer.echo(f"error: {archive}: does not exist (give the folder of a layout-1 archive)",
                   err=True)
        raise typer.Exit(code=2)
    try:
        report = migrate_v1(archive, out, keep_backup=backup)
    except SkycastError as exc:
        typer.echo(f"error: {' '.join(str(exc).split())}", err=True)
        raise typer.Exit(code=1) from None
    if as_json:
        typer.echo(json.dumps(report))
        return
    if report.get("resumed_switch"):
        typer.echo(f"{report['archive']}: finished the switch of an earlier migration "
                   f"(layout 1 kept as {report['backup']})")
        return
    typer.echo(f"{report['archive']}: layout 2; {report['sites']} site(s), {report['images']} "
               f"images ({report['unfinished_slots']} unfinished slots kept empty), "
               f"{report['sensor_tables']} sensor tables, {report['products']} products, "
               f"{report['calibrations']} calibrations, {report['quarantine_records']} "
               f"quarantine records; {report['values_checked']} values checked, "
               f"{report['values_differing']} differ"
               + (f"; layout 1 kept as {report['backup']}" if report.get("backup") else ""))


def register(app: typer.Typer) -> None:
    """Add ``migrate`` to the ``skycast`` app."""
    app.command("migrate")(migrate)
