"""The nightly run's ingest stage (:mod:`skycast.tasks.nightly_stages`): twin scenes, image
folders and sensor files of the site-day into the archive, and the digest of those inputs that
keys the stage's checkpoint."""

from __future__ import annotations

import glob
from pathlib import Path
from typing import Any

import pandas as pd

from skycast.errors import BadInputError
from skycast.nightly_config import (
    ImageFolderSource,
    SensorFileSource,
    TwinSource,
)
from skycast.tasks.nightly_context import StageContext, file_digest, resolve_path, sha

__all__ = ["ingest_inputs", "stage_ingest"]

def ingest_inputs(ctx: StageContext) -> dict:
    out = []
    for src in ctx.site.sources:
        d = src.model_dump(mode="json")
        if isinstance(src, TwinSource):
            d["digest"] = file_digest(resolve_path(src.scene, ctx.configs_dir))
        else:
            path = src.path.format(day=ctx.day)
            files = sorted(glob.glob(str(Path(path) / "**" / "*"), recursive=True)
                           if Path(path).is_dir() else glob.glob(path))
            d["files"] = sha([(f, Path(f).stat().st_size, Path(f).stat().st_mtime_ns)
                               for f in files if Path(f).is_file()])
        out.append(d)
    return {"sources": out}


def stage_ingest(ctx: StageContext) -> dict:

    res: dict[str, Any] = {}
    skip_bad = ctx.site.options.ingest.skip_bad
    for src in ctx.site.sources:
        if isinstance(src, TwinSource):
            from skycast.tasks.twin import run_twin_generate_local

            # the twin renders UTC days: the day holding the solar day's noon
            noon = ctx.start + pd.Timedelta(hours=12)
            r = run_twin_generate_local(resolve_path(src.scene, ctx.configs_dir), ctx.archive,
                                        noon.strftime("%Y-%m-%d"), 1)
            res[f"twin:{Path(src.scene).stem}"] = {k: r[k] for k in ("times", "images_written")}
        elif isinstance(src, ImageFolderSource):
            res[f"images:{Path(src.instrument).stem}"] = _ingest_folder(ctx, src, skip_bad)
        elif isinstance(src, SensorFileSource):
            res[f"sensors:{src.network}"] = _ingest_sensors(ctx, src, skip_bad)
    if not ctx.site.sources:
        ctx.log.warning("site %s: no data sources configured; ingest does nothing", ctx.site.id)
    return res


def _ingest_folder(ctx: StageContext, src: ImageFolderSource, skip_bad: bool) -> dict:
    from skycast.storage.configs import load_config
    from skycast.tasks.ingest import ingest_capture, plan_images, record_results

    folder = src.path.format(day=ctx.day)
    if not Path(folder).is_dir():
        ctx.log.warning("site %s day %s: image folder %s does not exist; nothing to ingest",
                        ctx.site.id, ctx.day, folder)
        return {"written": 0, "missing_folder": folder}
    if not ctx.site.site_config:
        raise BadInputError(f"nightly config: site {ctx.site.id}",
                            "an images source needs the site's site_config")
    site = load_config(resolve_path(ctx.site.site_config, ctx.configs_dir), "site")
    inst = load_config(resolve_path(src.instrument, ctx.configs_dir), "instrument")
    plan = plan_images(ctx.archive, site, inst, folder, reduce=src.reduce, skip_bad=skip_bad)
    fork = plan.fork()
    results = []
    for cap in plan.captures:
        r = ingest_capture(ctx.archive, site.id, inst.model_dump_json(), cap, fork=fork,
                           reduce=src.reduce)
        if r["status"] == "bad" and not skip_bad:
            record_results(plan, [r], skip_bad=False)  # drops the run, raises
        results.append(r)
    return {**record_results(plan, results, skip_bad=skip_bad), "rejected": len(plan.rejected)}


def _ingest_sensors(ctx: StageContext, src: SensorFileSource, skip_bad: bool) -> dict:
    from skycast.storage.configs import load_config
    from skycast.tasks.ingest import ingest_sensor_files

    paths = sorted(glob.glob(src.path.format(day=ctx.day)))
    if not paths:
        ctx.log.warning("site %s day %s: no sensor files match %s", ctx.site.id, ctx.day,
                        src.path)
        return {"files": 0}
    net = (load_config(resolve_path(src.network_config, ctx.configs_dir), "sensors")
           .model_dump_json() if src.network_config else None)
    out = ingest_sensor_files(ctx.archive, ctx.site.id, src.network, paths, format=src.format,
                              skip_bad=skip_bad, network_json=net)
    return {"files": len(paths), "times": sum(int(r.get("n_time", 0)) for r in out),
            "quarantined": sum(int(r.get("quarantined", 0)) for r in out)}
