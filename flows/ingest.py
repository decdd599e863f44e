"""Prefect ingest flows: sky images (one task per capture on a Dask cluster) and sensor files.

Runs with no setup: :func:`skycast.flows.runtime.configure_prefect` selects Prefect's temporary local
server with analytics off, and :func:`skycast.flows.runtime.dask_task_runner` starts a local
``distributed.LocalCluster`` unless a scheduler address is given.

Order of work (images): discovery and the plan (new slots of the cube) run once in the flow,
which holds the run (one transaction); captures run in parallel, each writing its own chunks into
its own share (fork) of the run; the flow merges the shares, adds the quarantine records and
commits once. A bad capture without ``skip_bad`` drops the run: nothing is stored.
"""

from __future__ import annotations

import os
from contextlib import contextmanager

from skycast.flows.runtime import configure_prefect, dask_task_runner

configure_prefect()

from prefect import flow, unmapped  # noqa: E402

from skycast.storage.configs import load_config  # noqa: E402
from skycast.tasks.ingest import (  # noqa: E402
    ingest_capture_task,
    ingest_sensor_file_task,
    plan_images,
    record_results,
)

__all__ = ["ingest_images_flow", "ingest_sensors_flow", "run_ingest_images", "run_ingest_sensors"]


@flow(name="ingest-images", log_prints=False)
def ingest_images_flow(
    archive: str,
    site_config: str,
    instrument_config: str,
    source: str,
    reduce: int = 1,
    skip_bad: bool = False,
    overwrite: bool = False,
) -> dict:
    """Ingest a folder of images or exposure brackets into the archive.

    Returns the counts of captures ``written``, already ``done`` and ``bad`` (quarantined),
    plus ``rejected`` (inputs quarantined at discovery).
    """
    site = load_config(site_config, "site")
    inst = load_config(instrument_config, "instrument")
    plan = plan_images(archive, site, inst, source, reduce=reduce, skip_bad=skip_bad)
    # each capture writes into its own share (fork) of the run; the flow merges them and
    # commits once, so the archive changes only if the run succeeds (docs/ARCHIVE.md)
    futures = ingest_capture_task.map(
        unmapped(archive), unmapped(site.id), unmapped(inst.model_dump_json()), plan.captures,
        fork=[plan.fork() for _ in plan.captures], reduce=unmapped(reduce),
        overwrite=unmapped(overwrite))
    try:
        results = [f.result() for f in futures]
    except BaseException:
        plan.run.abort()
        raise
    counts = record_results(plan, results, skip_bad=skip_bad)
    return {**counts, "rejected": len(plan.rejected)}


@flow(name="ingest-sensors", log_prints=False)
def ingest_sensors_flow(
    archive: str,
    paths: list[str],
    site: str,
    network: str,
    format: str = "auto",  # noqa: A002
    skip_bad: bool = False,
    network_config: str | None = None,
    options: dict | None = None,
    site_json: str | None = None,
) -> list[dict]:
    """Ingest sensor files one after another into ``/<site>/sensors/<network>``.

    Files of one network are merged into one table, so they run in sequence, each in the share
    (fork) the previous one returned; the flow commits all files at once at the end.
    """
    from skycast.storage.archive import Archive

    net_json = load_config(network_config, "sensors").model_dump_json() if network_config else None
    run = Archive(archive, "a").begin(f"ingest sensors {site}/{network}")
    fork = run.fork()
    out = []
    for p in paths:
        fut = ingest_sensor_file_task.submit(archive, site, network, p, format=format,
                                             skip_bad=skip_bad, network_json=net_json,
                                             options=options, fork=fork,
                                             site_json=site_json)
        res = fut.result()
        fork = res.pop("fork")
        out.append(res)
    run.merge([fork])
    run.commit()
    return out


@contextmanager
def _shared_temporary_server():
    """One temporary Prefect server for the flow and its Dask workers.

    Without an API URL every process that runs a task (each Dask worker) would start its own
    temporary server; starting one here and exporting ``PREFECT_API_URL`` lets the worker
    processes (which inherit the environment) report to the same one.
    """
    from prefect.settings import PREFECT_API_URL, temporary_settings

    if os.environ.get("PREFECT_API_URL") or PREFECT_API_URL.value():
        yield
        return
    from prefect.server.api.server import SubprocessASGIServer

    server = SubprocessASGIServer()  # the process-wide instance Prefect itself uses
    was_running = server.running
    server.start()
    os.environ["PREFECT_API_URL"] = server.api_url
    try:
        with temporary_settings({PREFECT_API_URL: server.api_url}):
            yield
    finally:
        os.environ.pop("PREFECT_API_URL", None)
        if not was_running:
            server.stop()


def run_ingest_images(*args, dask_address: str | None = None, n_workers: int | None = None,
                      memory_limit: str = "4GB", **kwargs) -> dict:
    """Run :func:`ingest_images_flow` on a Dask task runner (local cluster by default).

    ``memory_limit`` is per local worker: a full-resolution 6000x4000 WAHRSIS JPEG bracket
    needed about 2.1 GB resident (measured), so Dask's nanny would restart a 2 GB worker.
    """
    import logging

    for name in ("distributed", "distributed.nanny", "distributed.scheduler",
                 "distributed.core", "distributed.http.proxy", "prefect.task_runner.dask"):
        logging.getLogger(name).setLevel(logging.WARNING)
    runner = dask_task_runner(dask_address, n_workers=n_workers, memory_limit=memory_limit)
    with _shared_temporary_server():
        return ingest_images_flow.with_options(task_runner=runner)(*args, **kwargs)


def run_ingest_sensors(*args, **kwargs) -> list[dict]:
    """Run :func:`ingest_sensors_flow` (no cluster needed: the files run in sequence)."""
    return ingest_sensors_flow(*args, **kwargs)
