"""The ``skycast`` command line (typer + rich).

Sub-commands are registered below; each lives in its own ``flows/cli_*.py`` module.
"""

from __future__ import annotations

import typer

from skycast import __version__

app = typer.Typer(
    name="skycast",
    help="Minute-ahead solar forecasting from ground-based sky cameras.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)


@app.callback()
def _root() -> None:
    """skycast: sky images to cloud, irradiance and PV power forecasts and their skill."""


@app.command()
def version() -> None:
    """Print the skycast version."""
    typer.echo(__version__)


# --- sub-command registration (one line per module) -------------------------------------------
__import__("flows.cli_ingest").cli_ingest.register(app)  # ingest images|sensors, info
__import__("flows.cli_siting").cli_siting.register(app)  # siting CONFIG.yaml --out DIR


def main() -> None:  # console-script entry point
    app()


if __name__ == "__main__":
    main()
