"""``skycast examples list|copy``: the configurations shipped inside the package.

Every verb that reads a configuration takes a path or the id of a shipped file (``--pair
wahrsis``, ``twin generate demo``, ``--config example``, ``--site wahrsis-ntu``; resolved by
:func:`skycast.storage.configs.resolve_config`). ``examples list`` prints the ids per folder and
where they are installed; ``examples copy DIR`` writes them to ``DIR/<folder>/<id>.yaml`` to be
edited (files already there are kept unless ``--force``), and ``--configs DIR`` then reads the
copies' relative paths from there.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_options import JsonOption, usage_error
from skycast.flows.cli_output import emit_json, stdout_console

app = typer.Typer(help="The configurations shipped with skycast: list them or copy them out.",
                  no_args_is_help=True)

_USED_BY = {
    "domains": "forecast --domain ID",
    "experiments": "compare ID",
    "instruments": "ingest images --instrument-config ID",
    "nightly": "nightly run|serve, reprocess --config ID",
    "pairs": "stereo, stereo-days --pair ID",
    "sensors": "ingest sensors --network-config ID",
    "sites": "forecast-folder, calibrate-track --site ID; ingest --site-config ID",
    "siting": "siting ID",
    "twin": "twin generate ID",
}


def _folders(kind: list[str] | None) -> list[str]:
    from skycast.storage.configs import SHIPPED_FOLDERS

    bad = [k for k in kind or [] if k not in SHIPPED_FOLDERS]
    if bad:
        raise usage_error("--kind", f"{', '.join(bad)}: not a folder of shipped configs "
                          f"(folders: {', '.join(SHIPPED_FOLDERS)})")
    return list(kind) if kind else list(SHIPPED_FOLDERS)


@app.command("list")
def list_cmd(
    kind: Annotated[list[str] | None, typer.Option(
        "--kind", metavar="FOLDER", help="Only this folder (repeatable): domains, experiments, instruments, "
        "nightly, pairs, sensors, sites, siting, twin")] = None,
    as_json: JsonOption = False,
) -> None:
    """The shipped configuration ids, per folder, and the verbs that take them."""
    from skycast.storage.configs import default_configs_dir, shipped_ids

    folders = _folders(kind)
    out = {"installed_at": str(default_configs_dir()),
           "configs": {f: shipped_ids(f) for f in folders}}
    if as_json:
        emit_json(out)
        return
    from rich.table import Table

    tab = Table(title=f"shipped configs ({out['installed_at']})")
    tab.add_column("folder")
    tab.add_column("ids", overflow="fold")
    tab.add_column("used by", overflow="fold")
    for f in folders:
        tab.add_row(f, ", ".join(out["configs"][f]), _USED_BY.get(f, ""))
    stdout_console().print(tab)


@app.command("copy")
def copy_cmd(
    dest: Annotated[Path, typer.Argument(help="Folder to write <folder>/<id>.yaml into "
                                         "(created if absent)")],
    kind: Annotated[list[str] | None, typer.Option(
        "--kind", metavar="FOLDER", help="Only this folder (repeatable; default: all)")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite files already in DEST")]
    = False,
    as_json: JsonOption = False,
) -> None:
    """Write the shipped configurations out to edit (DEST/pairs/wahrsis.yaml, ...)."""
    from skycast.storage.configs import copy_shipped

    if dest.exists() and not dest.is_dir():
        raise usage_error("DEST", f"{dest}: exists and is not a folder")
    written = copy_shipped(dest, folders=_folders(kind), overwrite=force)
    if as_json:
        emit_json({"dest": str(dest), "written": written})
        return
    stdout_console().print(f"wrote {len(written)} config files under {dest}"
                           + ("" if force else " (files already there kept; --force "
                              "overwrites)"), highlight=False)


def register(root: typer.Typer) -> None:
    """Add ``skycast examples list|copy``."""
    root.add_typer(app, name="examples")
