"""The nightly run: every configured site and solar day, stages in order, on Dask.

``nightly_flow`` (a Prefect flow) submits one task per site and solar day
(:func:`skycast.tasks.nightly.run_site_day`: URIs, ids and the day pass, never arrays) to the
task runner, a local ``distributed.LocalCluster`` unless ``--dask-address`` names an existing
scheduler. Sites run in parallel; the days of one site run in order (each waits for the day
before it), because the calibration refresh and the clear-sky library of a day build on the
days before it, so a result never depends on which worker was faster. Every stage of a site-day
commits its products and then a checkpoint, so a rerun after a crash does only what is
missing. The flow logs through Prefect's logger and publishes the run's report as a Markdown
artifact (key ``skycast-nightly``).

``nightly_serve`` makes it a deployment with the config's cron schedule (``flow.serve``);
``run_nightly_local`` runs the same site-days in this process, without Prefect or Dask.
"""

from __future__ import annotations

import logging
import os

import pandas as pd

from skycast.flows.runtime import configure_prefect, dask_task_runner

configure_prefect()

from prefect import flow, get_run_logger, task  # noqa: E402

from skycast.errors import SkycastError  # noqa: E402
from skycast.flows.nightly_gaps import site_day_gaps  # noqa: E402
from skycast.nightly_config import STAGES, NightlyConfig, solar_days  # noqa: E402
from skycast.storage.configs import load_config  # noqa: E402
from skycast.tasks.nightly import run_site_day  # noqa: E402

__all__ = ["nightly_flow", "run_nightly", "run_nightly_local", "nightly_serve", "plan_days",
           "ARTIFACT_KEY"]

ARTIFACT_KEY = "skycast-nightly"


def plan_days(cfg: NightlyConfig, start: str | None, end: str | None,
              sites: list[str] | None) -> tuple[list[str], list[str]]:
    """The sites and days a run covers: ``start``..``end`` inclusive, or the scheduled day
    (today UTC minus the schedule's ``lag_days``) when neither is given."""
    if start is None and end is None:
        day = (pd.Timestamp.now("UTC").normalize()
               - pd.Timedelta(days=cfg.schedule.lag_days)).strftime("%Y-%m-%d")
        start = end = day
    start = start or end
    end = end or start
    try:
        days = solar_days(start, end)
    except ValueError as exc:
        raise SkycastError(f"--start/--end: {exc}") from None
    ids = [s.id for s in cfg.sites]
    if sites:
        unknown = [s for s in sites if s not in ids]
        if unknown:
            raise SkycastError(f"--sites: {unknown} not in the nightly config (sites: {ids})")
        ids = [s for s in ids if s in sites]
    return ids, days


def _check_stages(stages: list[str] | None) -> list[str] | None:
    if stages is None:
        return None
    bad = [s for s in stages if s not in STAGES]
    if bad:
        raise SkycastError(f"--stages: unknown {bad} (stages: {', '.join(STAGES)})")
    return list(stages)


def summary_markdown(results: list[dict], failures: list[dict]) -> str:
    """The run's report: every site-day's report, then the failures."""
    parts = [r["report"] for r in results]
    if failures:
        parts.append("# Failed site-days\n\n" + "\n".join(
            f"- {f['site']} {f['day']}: {f['error']}" for f in failures) + "\n")
    return "\n".join(parts) if parts else "# skycast nightly\n\nnothing to do\n"


def _summary(results: list[dict], failures: list[dict]) -> dict:
    return {"site_days": [{"site": r["site"], "day": r["day"], "stages": {
        k: v["status"] for k, v in r["stages"].items()},
        "lock_takeover": r.get("lock_takeover")} for r in results],
        "failed": failures}


@task(name="nightly-site-day")
def site_day_task(archive: str, config_json: str, site: str, day: str,
                  stages: list[str] | None = None, configs_dir: str | None = None) -> dict:
    """One site and solar day (:func:`skycast.tasks.nightly.run_site_day`) on a worker."""
    return run_site_day(archive, config_json, site, day, stages=stages,
                        configs_dir=configs_dir, logger=get_run_logger())


@flow(name="skycast-nightly", log_prints=False)
def nightly_flow(archive: str, config: str, start: str | None = None, end: str | None = None,
                 sites: list[str] | None = None, stages: list[str] | None = None,
                 configs_dir: str | None = None) -> dict:
    """Run the nightly stages over ``sites`` x solar days ``start``..``end`` (inclusive).

    Parameters
    ----------
    archive : archive URL (local path, ``s3://``, ``gs://``)
    config : nightly config YAML (``configs/nightly/*.yaml``)
    start, end : first and last solar day ``YYYY-MM-DD`` (default: the scheduled day)
    sites : subset of the config's site ids
    stages : subset of ``ingest, calibrate, detect, motion, height, forecast, verify, report``
    """
    from prefect.artifacts import create_markdown_artifact

    log = get_run_logger()
    cfg = load_config(config, NightlyConfig)
    ids, days = plan_days(cfg, start, end, sites)
    stages = _check_stages(stages)
    cfg_json = cfg.model_dump_json()
    log.info("nightly: %d site(s) x %d day(s) (%s .. %s)", len(ids), len(days), days[0],
             days[-1])
    futs = []
    for site in ids:
        prev = None
        for day in days:  # a site's days in order: each builds on the day before
            fut = site_day_task.with_options(name=f"nightly-{site}-{day}").submit(
                archive, cfg_json, site, day, stages=stages, configs_dir=configs_dir,
                wait_for=[prev] if prev is not None else None)
            futs.append((site, day, fut))
            prev = fut
    results, failures = [], []
    for site, day, fut in futs:
        try:
            results.append(fut.result())
        except Exception as exc:  # noqa: BLE001 - reported below, the run fails at the end
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            failures.append({"site": site, "day": day, "error": msg})
            log.error("site %s day %s failed: %s", site, day, msg)
    create_markdown_artifact(markdown=summary_markdown(results, failures), key=ARTIFACT_KEY,
                             description=f"skycast nightly {days[0]}..{days[-1]}")
    if failures:
        raise SkycastError(f"nightly: {len(failures)} of {len(futs)} site-day(s) failed; first: "
                           f"{failures[0]['site']} {failures[0]['day']}: "
                           f"{failures[0]['error']}; 'current' still shows the last complete "
                           "version")
    gaps = site_day_gaps(results)
    if gaps:
        log.warning("nightly: partial: %d gap(s), no version published; first: %s", len(gaps),
                    gaps[0])
        return {**_summary(results, failures), "version": None, "partial": gaps}
    version = _publish(archive)
    log.info("nightly: complete; version %s is current", version["version"])
    return {**_summary(results, failures), "version": version}


def _publish(archive: str) -> dict:
    """Every site-day finished: tag the archive and move ``current`` to it."""
    from skycast.storage.archive import Archive
    from skycast.storage.versions import publish_version

    return publish_version(Archive(archive, "a"))


def run_nightly(archive: str, config: str, start: str | None = None, end: str | None = None,
                *, sites: list[str] | None = None, stages: list[str] | None = None,
                configs_dir: str | None = None, dask_address: str | None = None,
                n_workers: int | None = None, memory_limit: str = "3GB") -> dict:
    """Run :func:`nightly_flow` on a Dask task runner (a local cluster unless ``dask_address``).

    One temporary Prefect server serves the flow and its workers unless ``PREFECT_API_URL``
    points at a running one (``prefect server start``).
    """
    from skycast.flows.ingest import _shared_temporary_server

    for name in ("distributed", "distributed.nanny", "distributed.scheduler",
                 "distributed.core", "prefect.task_runner.dask"):
        logging.getLogger(name).setLevel(logging.WARNING)
    runner = dask_task_runner(dask_address, n_workers=n_workers, memory_limit=memory_limit)
    with _shared_temporary_server():
        return nightly_flow.with_options(task_runner=runner)(
            archive, config, start, end, sites=sites, stages=stages, configs_dir=configs_dir)


def run_nightly_local(archive: str, config: str, start: str | None = None,
                      end: str | None = None, *, sites: list[str] | None = None,
                      stages: list[str] | None = None, configs_dir: str | None = None,
                      logger: logging.Logger | None = None) -> dict:
    """The same site-days in this process, one after another (no Prefect, no Dask).

    A failing site-day stops the run (its error is raised); what finished before stays
    checkpointed, so the rerun resumes.
    """
    cfg = load_config(config, NightlyConfig)
    ids, days = plan_days(cfg, start, end, sites)
    stages = _check_stages(stages)
    cfg_json = cfg.model_dump_json()
    results = [run_site_day(archive, cfg_json, site, day, stages=stages,
                            configs_dir=configs_dir, logger=logger)
               for site in ids for day in days]
    gaps = site_day_gaps(results)
    if gaps:  # a partial run publishes no version: current keeps the last complete one
        return {**_summary(results, []), "version": None, "partial": gaps,
                "report": summary_markdown(results, [])}
    return {**_summary(results, []), "version": _publish(archive),
            "report": summary_markdown(results, [])}


def nightly_serve(archive: str, config: str, *, name: str = "skycast-nightly",
                  sites: list[str] | None = None, stages: list[str] | None = None,
                  configs_dir: str | None = None, dask_address: str | None = None) -> None:
    """Serve :func:`nightly_flow` as a deployment on the config's cron schedule (blocks).

    Each scheduled run processes the solar day ``lag_days`` before its start (UTC). Needs a
    Prefect API (``prefect server start``; ``PREFECT_API_URL``), else Prefect's temporary
    server runs for as long as this process does.
    """
    from prefect.schedules import Cron

    cfg = load_config(config, NightlyConfig)
    runner = dask_task_runner(dask_address)
    fl = nightly_flow.with_options(task_runner=runner)
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "INFO")
    fl.serve(name=name, schedules=[Cron(cfg.schedule.cron, timezone=cfg.schedule.timezone)],
             parameters={"archive": archive, "config": str(config), "sites": sites,
                         "stages": stages, "configs_dir": configs_dir},
             description="skycast nightly run (docs/NIGHTLY.md)")
