"""Prefect flow of cloud detection over an archive (seed section 4.2), and its demo hooks.

``detect_flow``: optionally (re)build the clear-sky library from the clear images of a window
of days (one task; a nightly run passes the previous day), plan the product (one process
extends the template), detect blocks of images in parallel on Dask (each block writes its own
chunk-aligned regions and ledger entries, so a rerun skips finished images), then record the
provenance. ``run_detect`` runs it on a Dask task runner (local cluster by default) and
``run_detect_local`` runs the same plain functions in this process.

For the demo: :func:`demo_detect` (archive URL, site, instrument, window -> summary) and
:func:`report_section` (title, text, tables as DataFrames, matplotlib figures).
"""

from __future__ import annotations

import os
import time

from skycast.flows.runtime import configure_prefect, dask_task_runner

# on a loaded machine the temporary Prefect server can take longer than its default 20 s
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")

__all__ = ["detect_flow", "run_detect", "run_detect_local", "demo_detect", "report_section"]


def _parse_days(csl_days: str | None) -> tuple[str, str] | None:
    if not csl_days:
        return None
    a, _, b = csl_days.partition("..")
    return a, (b or a)


def run_detect_local(archive: str, site: str, instrument: str, start: str | None = None,
                     end: str | None = None, *, method: str = "auto",
                     csl_days: str | None = None, overwrite: bool = False,
                     on_block=None, camera: str | None = None) -> dict:
    """The detect flow's work in this process (no Prefect, no Dask); ``camera`` names the
    geometry's source (:func:`skycast.tasks.detect.camera_geometry`)."""
    from skycast.tasks.detect import build_csl, detect_slots, finish_detect, plan_detect

    t0 = time.perf_counter()
    csl = None
    days = _parse_days(csl_days)
    if days:
        csl = build_csl(archive, site, instrument, *days)
    plan = plan_detect(archive, site, instrument, start, end, method=method,
                       overwrite=overwrite, camera=camera)
    n = 0
    for i, b in enumerate(plan["blocks"]):
        n += detect_slots(archive, site, instrument, b, method=plan["method"],
                          camera=camera)["written"]
        if on_block is not None:
            on_block(i + 1, len(plan["blocks"]))
    fin = finish_detect(archive, site, instrument, method=plan["method"], camera=camera,
                        start=start)
    sec = time.perf_counter() - t0
    return {"site": site, "instrument": instrument, "method": plan["method"], "written": n,
            "csl": csl, **{k: fin[k] for k in ("csl_version", "calibration_id", "product",
                                           "truth_assisted") if k in fin},
            "seconds": round(sec, 1), "images_per_s": round(n / sec, 2) if sec > 0 else None}


def _flow():
    from prefect import flow

    from skycast.tasks.detect import (
        build_csl_task,
        detect_slots_task,
        finish_detect_task,
        plan_detect_task,
    )

    @flow(name="detect", log_prints=False)
    def detect_flow(archive: str, site: str, instrument: str, start: str | None = None,
                    end: str | None = None, method: str = "auto",
                    csl_days: str | None = None, overwrite: bool = False,
                    camera: str | None = None) -> dict:
        t0 = time.perf_counter()
        csl = None
        days = _parse_days(csl_days)
        if days:
            csl = build_csl_task(archive, site, instrument, *days)
        plan = plan_detect_task(archive, site, instrument, start, end, method=method,
                                overwrite=overwrite, camera=camera)
        futs = [detect_slots_task.submit(archive, site, instrument, b, method=plan["method"],
                                         camera=camera)
                for b in plan["blocks"]]
        n = sum(f.result()["written"] for f in futs)
        fin = finish_detect_task(archive, site, instrument, method=plan["method"],
                                 camera=camera, start=start)
        sec = time.perf_counter() - t0
        return {"site": site, "instrument": instrument, "method": plan["method"],
                "written": n, "csl": csl,
                **{k: fin[k] for k in ("csl_version", "calibration_id", "product",
                                           "truth_assisted") if k in fin},
                "seconds": round(sec, 1), "images_per_s": round(n / sec, 2) if sec else None}

    return detect_flow


def detect_flow(*args, **kwargs):  # pragma: no cover - thin accessor
    """The Prefect flow (built on first use, after ``configure_prefect``)."""
    configure_prefect()
    return _flow()(*args, **kwargs)


def run_detect(archive: str, site: str, instrument: str, start: str | None = None,
               end: str | None = None, *, method: str = "auto", csl_days: str | None = None,
               overwrite: bool = False, dask_address: str | None = None,
               workers: int | None = None, camera: str | None = None) -> dict:
    """Run the flow on a Dask task runner (local cluster unless ``dask_address``)."""
    configure_prefect()
    fl = _flow().with_options(task_runner=dask_task_runner(dask_address, n_workers=workers))
    return fl(archive, site, instrument, start, end, method=method, csl_days=csl_days,
              overwrite=overwrite, camera=camera)


def demo_detect(archive: str, site: str, instrument: str, start: str | None = None,
                end: str | None = None, *, method: str = "auto", csl_days: str | None = None,
                dask_address: str | None = None) -> dict:
    """The detect stage for the demo: one instrument over a window of UTC days.

    With ``dask_address`` (the demo's cluster) it runs as a Prefect flow on it; otherwise in
    this process. Returns the flow's summary (method, images written, images/s, library
    version, calibration id).
    """
    if dask_address:
        return run_detect(archive, site, instrument, start, end, method=method,
                          csl_days=csl_days, dask_address=dask_address)
    return run_detect_local(archive, site, instrument, start, end, method=method,
                            csl_days=csl_days)


def report_section(archive: str, site: str, instruments: list[str] | None = None, *,
                   truth: bool = True, max_images: int = 40) -> dict:
    """Report content of the detect stage: ``title``, ``text``, ``tables`` (name ->
    DataFrame) and ``figures`` (name -> matplotlib Figure).

    Tables: per instrument the method, images, mean cloud / thin / thick fraction; where the
    archive holds twin truth, the method table (accuracy, binary accuracy, confusion) of
    every registered method on up to ``max_images`` images, outside 5 deg of the sun.
    Figures: for each instrument a preview beside its stored class mask (middle image).
    """
    from skycast.tasks.detect_report import detect_report

    return detect_report(archive, site, instruments, truth=truth, max_images=max_images)
