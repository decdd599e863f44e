"""Prefect flow of the motion stage (seed section 4.3) over archived images, on Dask.

``motion_flow`` plans blocks of image times, maps :func:`skycast.tasks.motion.estimate_block`
over them on the task runner (each block reads its own images; blocks overlap by one image so
every consecutive pair is estimated once), then runs the level-2 screening, the eq. 4.2 filter
and the layer split over the whole window in time order and writes ``motion/<instrument>``.

For the demo and the report: :func:`run_motion` (a local cluster unless a scheduler address is
given) and :func:`skycast.tasks.motion_report.motion_report_section`.
"""

from __future__ import annotations

import os

from skycast.flows.runtime import configure_prefect, dask_task_runner

# on a loaded machine Prefect's temporary server can take longer than its default 20 s
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
configure_prefect()

from prefect import flow, unmapped  # noqa: E402

from skycast.tasks.motion import (  # noqa: E402
    block_heights,
    estimate_block_task,
    finish_motion_task,
    heights_source,
    plan_motion,
)

__all__ = ["motion_flow", "run_motion", "demo_motion_stage"]


@flow(name="motion", log_prints=False)
def motion_flow(archive: str, site: str, instrument: str, start: str | None = None,
                end: str | None = None, method: str | None = None,
                height_m: float | None = None, camera: str = "auto",
                block_size: int = 30) -> dict:
    """Cloud motion of ``site/instrument`` over [start, end]; returns the product summary."""
    from skycast.motion.interface import DEFAULT_METHOD, get_method
    from skycast.storage.archive import Archive

    method = method or DEFAULT_METHOD
    get_method(method)
    blocks = plan_motion(archive, site, instrument, start, end, block_size=block_size)
    hs = block_heights(Archive(archive, "r"), site, blocks, height_m)
    futs = estimate_block_task.map(unmapped(archive), unmapped(site), unmapped(instrument),
                                   blocks, method=unmapped(method), height_m=[h for h, _ in hs],
                                   camera=unmapped(camera))
    records = [r for f in futs for r in f.result()]
    return finish_motion_task(archive, site, instrument, records, method=method,
                              height_m=hs[0][0], height_source=heights_source(hs),
                              camera=camera)


def run_motion(archive: str, site: str, instrument: str, *, dask_address: str | None = None,
               n_workers: int | None = None, **kwargs) -> dict:
    """Run :func:`motion_flow` on a Dask task runner (a local cluster by default)."""
    from skycast.flows.ingest import _shared_temporary_server

    runner = dask_task_runner(dask_address, n_workers=n_workers)
    with _shared_temporary_server():  # one server for the flow and its Dask workers
        return motion_flow.with_options(task_runner=runner)(archive, site, instrument, **kwargs)


def demo_motion_stage(archive: str, dask_address: str | None = None, *,
                      site: str = "twin-ucsd", instrument: str = "usi1",
                      start: str | None = None, end: str | None = None) -> dict:
    """The motion stage of the demo on the twin day: the stored calibration of the camera when
    the demo has fitted one, else its instrument config's nominal camera (never the twin's
    truth); the ceilometer's cloud base.

    ``start``, ``end``: the UTC window (default: every image). Returns the product summary plus
    ``camera`` (the source used: ``calibration`` or ``nominal``) and ``seconds``; the report
    section is :func:`skycast.tasks.motion_report.motion_report_section` (same archive, site,
    instrument).
    """
    import time

    t0 = time.perf_counter()
    runner = dask_task_runner(dask_address)
    out = motion_flow.with_options(task_runner=runner)(archive, site, instrument, start, end,
                                                       camera="auto")
    camera = out.get("camera_source", "auto")
    return {**out, "camera": camera, "seconds": round(time.perf_counter() - t0, 1)}
