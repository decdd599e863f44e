"""Prefect flow of the PV siting Pareto study (seed appendix A)."""

from __future__ import annotations

from prefect import flow, task

from skycast.tasks.siting import run_siting_study

siting_study = task(run_siting_study, name="siting-study", retries=0)


@flow(name="siting")
def siting_flow(config_path: str, out_dir: str, population: int | None = None,
                generations: int | None = None, grid_check: bool | None = None,
                data_dir: str | None = None) -> dict:
    """Run the siting study a config describes and write its outputs into ``out_dir``."""
    return siting_study(config_path, out_dir, population=population, generations=generations,
                        grid_check=grid_check, data_dir=data_dir)
