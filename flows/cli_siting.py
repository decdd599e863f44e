"""``skycast siting CONFIG.yaml --out DIR``: the PV siting Pareto study (seed appendix A).

Output contract: for every percentile ``q`` of the config's ``study.percentiles``,
``DIR/pareto_p<q>.csv`` (``q`` written with ``%g``: ``pareto_p99.csv``, ``pareto_p99.99.csv``)
with columns ``energy_kwh``, ``ramp_kw_per_s`` and one ``w_<site>`` column per candidate site
(allocation fractions summing to 1), one row per front member, sorted by energy. Other tables,
the figures and ``report.html`` are written beside them (see docs/SITING.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_common import flow_failures
from skycast.flows.cli_options import Engine, EngineOption, JsonOption, config_callback
from skycast.flows.cli_output import emit_json, stdout_console


def siting(
    config: Annotated[Path, typer.Argument(
        help="Siting study YAML, or the id of a shipped study (hope-melpitz, pv-plant, ...)",
        callback=config_callback("siting", "CONFIG"))],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder", file_okay=False)],
    population: Annotated[int | None, typer.Option(min=2, help="NSGA-II population (default: "
                                                   "config)")] = None,
    generations: Annotated[int | None, typer.Option(min=1, help="NSGA-II generations "
                                                    "(default: config)")] = None,
    grid_check: Annotated[bool | None, typer.Option(
        "--grid-check/--no-grid-check", help="Exhaustive 1 % grid check (default: config)")]
    = None,
    data: Annotated[Path | None, typer.Option(
        "--data", help="Real data folder that a shipped study's sensor file is read under "
        "(the folder holding irradiance/) [default: $SKYCAST_SHARED_DATA, else "
        "../shared/data from the working folder]", file_okay=False)] = None,
    engine: EngineOption = Engine.local,
    as_json: JsonOption = False,
) -> None:
    """Energy-versus-ramp Pareto fronts of PV allocations over candidate sites."""
    if data is not None and not data.is_dir():
        from skycast.flows.cli_options import usage_error

        raise usage_error("--data", f"{data}: no such folder")
    data_dir = None if data is None else str(data)
    if engine is Engine.prefect:
        from skycast.flows.runtime import configure_prefect

        configure_prefect()
        from skycast.flows.siting import siting_flow

        with flow_failures("siting flow", "rerun it"):
            res = siting_flow(str(config), str(out), population, generations, grid_check,
                              data_dir)
    else:
        from skycast.tasks.siting import run_siting_study

        res = run_siting_study(str(config), str(out), population=population,
                               generations=generations, grid_check=grid_check,
                               data_dir=data_dir)
    sf = res["summary"]["seed_finding"]
    if as_json:
        emit_json({"out": str(out), "files": res["files"], "seed_finding": sf})
        return
    console = stdout_console()
    for name in sorted(n for n in res["files"] if n.startswith("pareto_p")):
        console.print(f"wrote {res['files'][name]}", highlight=False)
    console.print(
        f"P{sf['percentile']:g}: {100 * sf['ramp_reduction']:.1f} % lower ramps for "
        f"{100 * sf['energy_drop']:.2f} % less energy; report: {Path(out) / 'report.html'}",
        highlight=False)


def register(app: typer.Typer) -> None:
    """Add the ``siting`` command to the ``skycast`` application."""
    app.command("siting")(siting)
