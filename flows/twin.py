"""Prefect flow generating a multi-day twin archive in parallel with Dask.

``twin_generate`` plans the archive (site, image cubes, truth templates, static truth), then
submits one render task per block of 20 times (all cameras) to a ``DaskTaskRunner`` (a local
cluster, or an existing scheduler with ``dask_address``), and writes the sensor records and layer
truth. Every task writes its own chunks into its own share (fork) of one run, which the flow
merges and commits once: the archive shows the generated days completely or not at all, and a
rerun only renders images the archive does not hold finished.
"""

from __future__ import annotations

import time

from skycast.flows.runtime import configure_prefect, dask_task_runner

__all__ = ["twin_generate", "run_twin_generate", "run_twin_generate_local"]


def run_twin_generate_local(scene_path: str, archive_url: str, start: str, days: int = 1,
                            **kw) -> dict:
    """:func:`skycast.tasks.twin.run_twin_generate_local` (this process, no Prefect or Dask)."""
    from skycast.tasks.twin import run_twin_generate_local as run

    return run(scene_path, archive_url, start, days, **kw)


def _flow():
    from prefect import flow

    from skycast.tasks.twin import plan_twin, render_block_task, write_twin_sensors_task

    @flow(name="twin-generate", log_prints=False)
    def twin_generate(scene_path: str, archive_url: str, start: str, days: int = 1,
                      overwrite: bool = False, block_size: int = 20) -> dict:
        t0 = time.perf_counter()
        # the plan runs here, in the flow: it holds the run every task writes a share of
        plan = plan_twin(archive_url, scene_path, start, days, block_size=block_size)
        run = plan["run"]
        futs = [render_block_task.submit(archive_url, scene_path, b["times"], fork=run.fork(),
                                         overwrite=overwrite) for b in plan["blocks"]]
        sens = write_twin_sensors_task.submit(archive_url, scene_path, start, days,
                                              fork=run.fork())
        try:
            results = [f.result() for f in futs]
            s = sens.result()
        except BaseException:
            run.abort()
            raise
        run.merge([r["fork"] for r in results] + [s["fork"]])
        run.commit()
        return {"times": plan["n_times"], "images_written": sum(r["written"] for r in results),
                "blocks": len(plan["blocks"]), "sensor_times": s["times"],
                "seconds": round(time.perf_counter() - t0, 1)}

    return twin_generate


def twin_generate(*args, **kwargs):  # pragma: no cover - thin accessor
    """The Prefect flow object (built on first use, after ``configure_prefect``)."""
    return _flow()(*args, **kwargs)


def run_twin_generate(scene_path: str, archive_url: str, start: str, days: int = 1, *,
                      dask_address: str | None = None, workers: int | None = None,
                      overwrite: bool = False, block_size: int = 20) -> dict:
    """Run the flow on a Dask task runner (local cluster unless ``dask_address``)."""
    configure_prefect()
    fl = _flow().with_options(task_runner=dask_task_runner(dask_address, n_workers=workers))
    return fl(scene_path, archive_url, start, days, overwrite=overwrite, block_size=block_size)
