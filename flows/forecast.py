"""Prefect flows of the forecast stage (seed chapter 6) and its evaluation (sections 6.5.2, 7.3).

``forecast_flow`` plans blocks of issue times (the images of a window), maps
:func:`skycast.tasks.forecast.forecast_block` over them on the Dask task runner (each block
reads its own images, motion, height and measurements, and writes its cube to a scratch store)
and writes the product ``forecast/<instrument>`` once, from the flow's process (one
transaction). ``evaluate_flow`` verifies the product against the measurements with the
accumulators of :mod:`skycast.verify`, block by block on Dask and merged
(:func:`skycast.tasks.forecast_eval.evaluate_forecast`).

:func:`run_forecast` and :func:`run_evaluate` run them on a local cluster (or
``dask_address``), or in this process (``engine="local"``: no Prefect, no cluster).
"""

from __future__ import annotations

import os
import time

from skycast.flows.runtime import configure_prefect, dask_task_runner

configure_prefect()

from prefect import flow, unmapped  # noqa: E402

from skycast.tasks.forecast import finish_forecast_task, forecast_block_task  # noqa: E402
from skycast.tasks.forecast_run import (  # noqa: E402
    forecast_kwargs,
    plan_forecast_run,
    run_forecast_local,
    scratch_for,
)
from skycast.tasks.forecast_run import forecast_provenance as _provenance  # noqa: E402

__all__ = ["forecast_flow", "evaluate_flow", "run_forecast", "run_evaluate", "forecast_kwargs",
           "demo_forecast_stage", "demo_forecast", "demo_forecast_section"]


@flow(name="forecast", log_prints=False)
def forecast_flow(archive: str, site: str, instrument: str, domain: str,
                  start: str | None = None, end: str | None = None,
                  issue_every_s: float | None = None, block_size: int = 60,
                  options: dict | None = None) -> dict:
    """Forecast every image of ``site/instrument`` in [start, end]; write the product."""
    opts = dict(options or {})
    blocks = plan_forecast_run(archive, site, instrument, start, end, opts,
                               issue_every_s=issue_every_s, block_size=block_size)
    scratch = scratch_for(archive)
    futs = forecast_block_task.map(unmapped(archive), unmapped(site), unmapped(instrument),
                                   blocks, domain=unmapped(domain), scratch_dir=unmapped(scratch),
                                   **{k: unmapped(v) for k, v in opts.items()})
    results = [f.result() for f in futs]
    out = finish_forecast_task(archive, site, instrument, results,
                               provenance=_provenance(site, instrument, domain, start, end, opts))
    if os.path.isdir(scratch) and not os.listdir(scratch):
        os.rmdir(scratch)
    return out


@flow(name="evaluate", log_prints=False)
def evaluate_flow(archive: str, site: str, instrument: str, start: str | None = None,
                  end: str | None = None, options: dict | None = None) -> dict:
    """Verify ``forecast/<instrument>`` over [start, end] (``options`` of
    :func:`skycast.tasks.forecast_eval.evaluate_forecast`)."""
    from skycast.tasks.forecast_eval import evaluate_forecast

    return evaluate_forecast(archive, site, instrument, start, end, **(options or {}))


def run_forecast(archive: str, site: str, instrument: str, domain: str, *,
                 start: str | None = None, end: str | None = None,
                 issue_every_s: float | None = None, block_size: int = 60,
                 engine: str = "prefect", dask_address: str | None = None,
                 n_workers: int | None = None, **options) -> dict:
    """Run the forecast: ``engine="prefect"`` (a flow on Dask) or ``"local"`` (this process)."""
    t0 = time.perf_counter()
    opts = forecast_kwargs(**options)
    if engine == "local":
        out = run_forecast_local(archive, site, instrument, domain, start=start, end=end,
                                 issue_every_s=issue_every_s, block_size=block_size, **opts)
    else:
        from skycast.flows.ingest import _shared_temporary_server

        runner = dask_task_runner(dask_address, n_workers=n_workers)
        with _shared_temporary_server():
            out = forecast_flow.with_options(task_runner=runner)(
                archive, site, instrument, domain, start, end, issue_every_s, block_size, opts)
    return {**out, "seconds": round(time.perf_counter() - t0, 1)}


def run_evaluate(archive: str, site: str, instrument: str, *, start: str | None = None,
                 end: str | None = None, engine: str = "prefect",
                 dask_address: str | None = None, n_workers: int | None = None,
                 **options) -> dict:
    """Run the evaluation; its accumulator blocks run on a Dask client (a local cluster, or
    ``dask_address``) under ``engine="prefect"``, on threads under ``"local"``."""
    t0 = time.perf_counter()
    if engine == "local":
        from skycast.tasks.forecast_eval import evaluate_forecast

        out = evaluate_forecast(archive, site, instrument, start, end, **options)
    else:
        from distributed import Client, LocalCluster

        from skycast.flows.ingest import _shared_temporary_server

        if dask_address:
            client = Client(dask_address)
            cluster = None
        else:
            n = n_workers or min(2, os.cpu_count() or 1)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   memory_limit="2GB", dashboard_address=None)
            client = Client(cluster)
        try:
            with client.as_current(), _shared_temporary_server():
                out = evaluate_flow(archive, site, instrument, start, end, options)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return {**out, "seconds": round(time.perf_counter() - t0, 1)}


def demo_forecast_stage(archive: str, dask_address: str | None = None, *,
                        site: str = "twin-ucsd", instrument: str = "usi1",
                        domain: str = "twin-ucsd-demo", engine: str | None = None,
                        start: str | None = None, end: str | None = None) -> dict:
    """Forecast and evaluation on the demo twin day (``configs/twin/demo.yaml``).

    ``start``, ``end``: the UTC window of issue times (default: every image of the camera).

    Uses what the demo has made: the detection product ``cloud_class/<instrument>`` (else the
    default detector on each image), the stored calibration (else the instrument config's
    nominal camera; never the twin's truth), the motion product (the motion stage is run first when it is missing), the ceilometer's cloud
    height. Returns the forecast summary, the evaluation (clear-sky index of every measured
    target against persistence) and ``seconds``; the report section is
    :func:`skycast.tasks.forecast_report.forecast_report_section` (same archive, site,
    instrument, with ``evaluation``).
    """
    from skycast.storage.archive import Archive
    from skycast.storage.cameras import camera_for
    from skycast.tasks.forecast_eval import evaluate_forecast
    from skycast.tasks.forecast_inputs import class_product, open_product

    t0 = time.perf_counter()
    arc = Archive(archive, "r")
    cam = camera_for(arc, site, instrument, "auto")
    camera = cam.source  # calibration or nominal
    # a calibration seeded from truth: its products are the *_truth ones (skycast.truth)
    tr = bool(cam.truth_assisted)
    classes = "product" if open_product(arc, site, class_product(arc, site, instrument,
                                                                 truth=tr)) is not None \
        else "detect"
    stages = {}
    if open_product(arc, site, f"motion/{instrument}") is None and not (
            tr and open_product(arc, site, f"motion/{instrument}_truth") is not None):
        from skycast.flows.motion import demo_motion_stage

        stages["motion"] = demo_motion_stage(archive, dask_address, site=site,
                                             instrument=instrument, start=start, end=end)
    eng = engine or ("prefect" if dask_address else "local")
    fc = run_forecast(archive, site, instrument, domain, start=start, end=end, engine=eng,
                      dask_address=dask_address, camera=camera, classes=classes)
    ev = evaluate_forecast(archive, site, instrument, start, end, variable="kt")
    return {**stages, "forecast": fc, "evaluation": ev, "camera": camera, "classes": classes,
            "seconds": round(time.perf_counter() - t0, 1)}


def demo_forecast(archive: str, *, dask_address: str | None = None, **kwargs) -> dict:
    """The demo's forecast stage (``skycast.flows.demo_stages``): :func:`demo_forecast_stage`."""
    return demo_forecast_stage(archive, dask_address, **kwargs)


def demo_forecast_section(archive: str, out: dict, *, site: str = "twin-ucsd",
                          instrument: str = "usi1") -> dict:
    """The demo report's forecast section from :func:`demo_forecast`'s result:
    :func:`skycast.tasks.forecast_report.forecast_report_section`."""
    from skycast.tasks.forecast_report import forecast_report_section

    return forecast_report_section(archive, site, instrument, out["evaluation"],
                                   seconds=out.get("seconds"))
