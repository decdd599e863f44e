"""Prefect flow of the height stage: stereo heights over an archive's days (seed chapter 5).

``stereo_flow`` lists the UTC days from ``start`` to ``end``, runs one task per day (every
simultaneous image pair of that day, in parallel on the task runner) and merges the records
into the ``height/<pair>`` product of the pair's site (``skycast.storage.heights``). Times
already in the product are skipped unless ``overwrite``, so an interrupted run resumes.
"""

from __future__ import annotations

import os
import time

from skycast.flows.runtime import configure_prefect, dask_task_runner

# Dask workers each start Prefect's temporary server; on a loaded machine that can take longer
# than Prefect's default 20 s.
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")

__all__ = ["stereo_flow", "run_stereo_flow"]


def _flow():
    from prefect import flow

    from skycast.tasks.height import prefect_tasks

    day_task, write_task = prefect_tasks()

    @flow(name="height-stereo", log_prints=False)
    def stereo_flow(pair: str, start: str, end: str, archive: str, data_dir: str | None = None,
                    configs_dir: str | None = None, method: str | None = None,
                    overwrite: bool = False) -> dict:
        import pandas as pd

        from skycast.errors import BadInputError
        from skycast.storage.archive import Archive
        from skycast.storage.heights import stored_times
        from skycast.storage.stereo import load_pair

        t0 = time.perf_counter()
        from skycast.height.pair_config import parse_pair
        from skycast.storage.configs import read_text

        # images, calibrations and masks: the pair's archive, else the output archive
        images_archive = parse_pair(read_text(pair), source=pair).archive or archive
        cfg, site, _ = load_pair(pair, configs_dir=configs_dir, archive=images_archive)
        days = pd.date_range(pd.Timestamp(start), pd.Timestamp(end), freq="D")
        if len(days) == 0:
            raise BadInputError("--start/--end", f"empty window {start} .. {end}")
        skip = []
        if not overwrite:
            try:
                skip = [t.isoformat() for t in stored_times(Archive(archive, "r"), site.id,
                                                            cfg.id)]
            except Exception:  # noqa: BLE001 - no archive or product yet: nothing to skip
                skip = []
        futs = [day_task.submit(pair, d.strftime("%Y-%m-%d"), data_dir=data_dir,
                                configs_dir=configs_dir, method=method,
                                archive=images_archive, skip=skip)
                for d in days]
        res = [f.result() for f in futs]
        records = [r for day in res for r in day["records"]]
        out = write_task(archive, pair, records, configs_dir=configs_dir, method=method,
                         images_archive=images_archive)
        return {**out, "days": len(days), "pairs": len(records),
                "skipped": sum(d["skipped"] for d in res),
                "failed": [f for d in res for f in d["failed"]],
                "seconds": round(time.perf_counter() - t0, 1)}

    return stereo_flow


def stereo_flow(*args, **kwargs):  # pragma: no cover - thin accessor
    """The Prefect flow object (built on first use, after ``configure_prefect``)."""
    return _flow()(*args, **kwargs)


def run_stereo_flow(pair: str, start: str, end: str, archive: str, *,
                    data_dir: str | None = None, configs_dir: str | None = None,
                    method: str | None = None, overwrite: bool = False,
                    dask_address: str | None = None, workers: int | None = None) -> dict:
    """Run :func:`stereo_flow` on a Dask task runner (local cluster unless ``dask_address``)."""
    configure_prefect()
    fl = _flow().with_options(task_runner=dask_task_runner(dask_address, n_workers=workers))
    return fl(pair, start, end, archive, data_dir=data_dir, configs_dir=configs_dir,
              method=method, overwrite=overwrite)
