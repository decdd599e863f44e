"""The ``skycast`` command line (typer + rich).

Sub-commands are registered below; each lives in its own ``flows/cli_*.py`` module. Errors and
exit codes are handled once, in :mod:`skycast.flows.cli_common`; verbosity and JSON output in
:mod:`skycast.flows.cli_output`.
"""

from __future__ import annotations

from importlib import import_module
from typing import Annotated

import typer

from skycast import __version__
from skycast.flows.cli_common import SkycastGroup
from skycast.flows.cli_output import set_verbosity

app = typer.Typer(
    name="skycast",
    cls=SkycastGroup,
    help="Minute-ahead solar forecasting from ground-based sky cameras.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"skycast {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_print_version, is_eager=True,
                                          help="Print the skycast version and exit")] = False,
    verbose: Annotated[int, typer.Option("--verbose", "-v", count=True,
                                         help="More log output on stderr (-vv: debug)")] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q",
                                        help="Errors only: no progress bars, no notes")] = False,
) -> None:
    """skycast: sky images to cloud, irradiance and PV power forecasts and their skill."""
    set_verbosity(-1 if quiet else verbose)


@app.command()
def version() -> None:
    """Print the skycast version."""
    typer.echo(__version__)


# --- sub-command registration (one line per module) -------------------------------------------
import_module("skycast.flows.cli_ingest").register(app)  # ingest images|sensors, info
import_module("skycast.flows.cli_demo").register(app)  # demo (the main job)
import_module("skycast.flows.cli_calibrate").register(app)  # calibrate, calibrate-track
import_module("skycast.flows.cli_siting").register(app)  # siting
import_module("skycast.flows.cli_twin").register(app)  # twin generate
import_module("skycast.flows.cli_detect").register(app)  # detect, detect-folder, detect-train
import_module("skycast.flows.cli_motion").register(app)  # motion, motion-folder
import_module("skycast.flows.cli_migrate").register(app)  # migrate (archive layout 1 -> 2)
import_module("skycast.flows.cli_characterise").register(app)  # characterise ...
import_module("skycast.flows.cli_stereo").register(app)  # stereo, stereo-days
import_module("skycast.flows.cli_evaluate").register(app)  # evaluate-table
import_module("skycast.flows.cli_forecast").register(app)  # forecast, evaluate, forecast-folder, compare
import_module("skycast.flows.cli_nightly").register(app)  # reprocess, nightly run|serve
import_module("skycast.flows.cli_examples").register(app)  # examples list|copy

# --- verb groups in `skycast --help` (and the README) -------------------------------------------
PANELS = {
    "Your own camera folder (no archive)": (
        "detect-folder", "motion-folder", "forecast-folder", "evaluate-table", "calibrate-track"),
    "Archive: ingest and stages": (
        "ingest", "info", "calibrate", "detect", "detect-train", "motion", "stereo",
        "stereo-days", "forecast", "evaluate", "calibrate-uncertainty", "migrate", "gc"),
    "Runs over days": ("demo", "reprocess", "nightly", "compare", "siting"),
    "Synthetic twin and lab": ("twin", "characterise"),
    "Help and setup": ("examples", "version"),
}


def _set_panels() -> None:
    where = {name: panel for panel, names in PANELS.items() for name in names}
    for info in list(app.registered_commands) + list(app.registered_groups):
        name = info.name or (info.callback.__name__ if info.callback else None)
        if name in where:
            info.rich_help_panel = where[name]
    order = {name: i for i, name in enumerate(n for names in PANELS.values() for n in names)}

    def key(info):
        return order.get(info.name or (info.callback.__name__ if info.callback else ""), 999)

    app.registered_commands.sort(key=key)
    app.registered_groups.sort(key=key)


_set_panels()


def _native_stdout_to_stderr() -> None:
    """Give stdout to this program's own output only: native libraries (icechunk's Rust log
    lines) write to file descriptor 1, which becomes a copy of stderr; Python's ``sys.stdout``
    (results, ``--json``) keeps the real stdout."""
    import os
    import sys

    try:
        sys.stdout.flush()
        real = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no usable descriptors (embedded use): leave them as they are
        return
    sys.stdout = open(real, "w", buffering=1, encoding=sys.stdout.encoding or "utf-8",  # noqa: SIM115
                      errors=getattr(sys.stdout, "errors", None) or "strict", closefd=True)


def main() -> None:  # console-script entry point
    _native_stdout_to_stderr()
    app()


if __name__ == "__main__":
    main()
