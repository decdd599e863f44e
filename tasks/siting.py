"""The PV siting study (seed appendix A) as one task: config path in, output folder out.

Prefect-free (``skycast siting --engine local`` imports no Prefect); the flow wraps it as a
Prefect task (:mod:`skycast.flows.siting`).
"""

from __future__ import annotations


def run_siting_study(config_path: str, out_dir: str, *, population: int | None = None,
                     generations: int | None = None, grid_check: bool | None = None,
                     data_dir: str | None = None) -> dict:
    """Read the sensors a siting config names, run every search and write all outputs.

    Parameters
    ----------
    config_path : str
        Siting YAML (``skycast.siting.config.SitingConfig``).
    out_dir : str
        Folder for ``pareto_p<q>.csv``, tables, figures and ``report.html``.
    population, generations : int, optional
        Override the config's NSGA-II settings.
    grid_check : bool, optional
        Override the config's exhaustive-grid check.
    data_dir : str, optional
        The real data folder a shipped study's ``shared/data/...`` path is read under
        (:func:`skycast.storage.siting_io.load_siting_config`).

    Returns
    -------
    dict
        ``files`` (name -> path), ``summary`` (the JSON summary).
    """
    import json

    from skycast.errors import BadInputError
    from skycast.siting.study import prepare, run_study, site_power
    from skycast.storage.siting_io import load_siting_config, read_sensors, write_study_outputs

    cfg = load_siting_config(config_path, data_dir=data_dir)
    upd = {k: v for k, v in {"population": population, "generations": generations,
                             "grid_check": grid_check}.items() if v is not None}
    if upd:
        cfg = cfg.model_copy(update={"study": cfg.study.model_copy(update=upd)})
    sensors = read_sensors(cfg)  # names the sensor file or archive group itself
    try:
        prep = prepare(site_power(sensors, cfg), cfg)
        result = run_study(prep, cfg)
    except BadInputError as exc:  # the science names a field ("dt_s", "site p67"): add the file
        raise BadInputError(str(config_path), _config_field(exc)) from None
    files = write_study_outputs(result, out_dir)
    summary = json.loads(files["summary.json"].read_text())
    return {"files": {k: str(v) for k, v in files.items()}, "summary": summary}


def _config_field(exc) -> str:
    """The reason of a science error, prefixed with the config field it concerns."""
    field = {"dt_s": "ramps.dt_s", "ramps": "ramps", "percentiles": "study.percentiles"}.get(
        exc.source, exc.source)
    return f"{field}: {exc.reason}"
