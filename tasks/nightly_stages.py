"""The stages of the nightly run for one site and solar day (``skycast.tasks.nightly``).

Each ``_stage_<name>(ctx)`` runs one stage for the site-day described by ``ctx`` through the
stage's own task functions (URIs, ids and time windows in, a JSON-able summary out) and decides
nothing scientific itself: it picks the window (the site's solar day), the instruments, and
whether a stage is due (the calibration's refresh rule). :data:`STAGE_FUNCS` maps stage names to
them; a stage missing there or whose package is not installed is reported as not available.
"""

from __future__ import annotations

import glob
import hashlib
import importlib.util
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from skycast.errors import BadInputError, SkycastError
from skycast.nightly_config import (
    ImageFolderSource,
    NightlyConfig,
    NightlySite,
    SensorFileSource,
    TwinSource,
)
from skycast.storage.archive import Archive

__all__ = ["STAGE_FUNCS", "UNAVAILABLE_MODULES", "stage_available", "resolve_path",
           "site_longitude", "report_markdown"]

UNAVAILABLE_MODULES = {"height": "skycast.tasks.height", "forecast": "skycast.tasks.forecast",
                       "verify": "skycast.tasks.verify"}
"""Stages whose package may not be part of this skycast yet: module that must exist."""


def stage_available(stage: str) -> bool:
    """Whether this skycast has the stage (its task module is importable)."""
    mod = UNAVAILABLE_MODULES.get(stage)
    return mod is None or importlib.util.find_spec(mod) is not None


def resolve_path(path: str, configs_dir: str | None) -> str:
    """An absolute path, a URL, or a path relative to the configs folder."""
    from skycast.storage.configs import default_configs_dir

    if "://" in path or Path(path).is_absolute():
        return path
    return str(Path(configs_dir or default_configs_dir()) / path)


def _sha(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _file_digest(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


@dataclass
class _Ctx:
    archive: str
    cfg: NightlyConfig
    site: NightlySite
    day: str
    start: pd.Timestamp  # UTC, naive (the archive's convention), inclusive
    end: pd.Timestamp  # exclusive
    configs_dir: str | None
    log: logging.Logger | logging.LoggerAdapter
    results: dict[str, dict] = field(default_factory=dict)

    @property
    def start_iso(self) -> str:
        return self.start.isoformat()

    @property
    def last_iso(self) -> str:  # inclusive end for stages that take an inclusive window
        return (self.end - pd.Timedelta(microseconds=1)).isoformat()

    def utc_dates(self) -> tuple[str, str]:
        return (self.start.strftime("%Y-%m-%d"),
                (self.end - pd.Timedelta(microseconds=1)).strftime("%Y-%m-%d"))

    def instruments(self) -> list[str]:
        arc = Archive(self.archive, "r")
        if self.site.id not in arc.sites():
            return []
        have = arc.instruments(self.site.id)
        if self.site.instruments is None:
            return have
        missing = sorted(set(self.site.instruments) - set(have))
        if missing:
            self.log.warning("site %s: configured instruments %s have no images in the "
                             "archive", self.site.id, missing)
        return [i for i in self.site.instruments if i in have]


def site_longitude(archive: str, site: NightlySite, configs_dir: str | None) -> float:
    """The site's longitude [deg east]: its site config, the archive's, or its twin scene's."""
    from skycast.storage.configs import load_config

    if site.site_config:
        return float(load_config(resolve_path(site.site_config, configs_dir), "site").longitude)
    for src in site.sources:
        if isinstance(src, TwinSource):
            from skycast.tasks.twin import load_scene

            sc = load_scene(resolve_path(src.scene, configs_dir))
            if sc.site.id != site.id:
                raise BadInputError(resolve_path(src.scene, configs_dir),
                                    f"twin scene is of site {sc.site.id!r}, not {site.id!r}")
            return float(sc.site.longitude)
    try:
        arc = Archive(archive, "r")
        cfg = arc.site_config(site.id) if site.id in arc.sites() else None
    except SkycastError:
        cfg = None
    if cfg is None:
        raise BadInputError(f"nightly config: site {site.id}", "no site_config, no twin source "
                            "and no site config stored in the archive: its solar day is unknown")
    return float(cfg.longitude)


# -- stages --------------------------------------------------------------------------------------

def _skipped(ctx: _Ctx, stage: str, inst: str, reason: str) -> dict:
    """Log that ``stage`` skipped instrument ``inst`` and why; the stage's record of it."""
    ctx.log.warning("site %s day %s %s: %s skipped: %s", ctx.site.id, ctx.day, inst, stage,
                    reason)
    return {"status": "skipped", "reason": reason}


def _per_instrument(ctx: _Ctx, instruments: list[str], fn: Callable[[str], dict], *,
                    groups: tuple[str, ...] = ()) -> dict:
    """``{instrument: fn(instrument)}`` in the given order, on up to ``threads`` threads of the
    nightly config (each instrument writes its own products in its own commits; the first
    exception is raised once all have finished). ``groups`` (below the site) are created
    first, so that the instruments' first commits do not all create them and conflict."""
    n = min(ctx.cfg.threads, len(instruments))
    if n <= 1:
        return {inst: fn(inst) for inst in instruments}
    arc = Archive(ctx.archive, "a")
    arc._ensure_site_id(ctx.site.id)
    paths = [f"{ctx.site.id}/{g}" for g in groups]
    arc.ensure_groups(paths)
    try:
        return _on_threads(instruments, fn, n)
    finally:  # groups nothing was written below (also one left by an interrupted run) go, so
        # the archive holds what a run on one thread leaves
        if paths:
            Archive(ctx.archive, "a").remove_empty_groups(paths)


def _on_threads(instruments: list[str], fn: Callable[[str], dict], n: int) -> dict:
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="skycast-stage") as ex:
        futs = {inst: ex.submit(fn, inst) for inst in instruments}
        return {inst: f.result() for inst, f in futs.items()}


def _ingest_inputs(ctx: _Ctx) -> dict:
    out = []
    for src in ctx.site.sources:
        d = src.model_dump(mode="json")
        if isinstance(src, TwinSource):
            d["digest"] = _file_digest(resolve_path(src.scene, ctx.configs_dir))
        else:
            path = src.path.format(day=ctx.day)
            files = sorted(glob.glob(str(Path(path) / "**" / "*"), recursive=True)
                           if Path(path).is_dir() else glob.glob(path))
            d["files"] = _sha([(f, Path(f).stat().st_size, Path(f).stat().st_mtime_ns)
                               for f in files if Path(f).is_file()])
        out.append(d)
    return {"sources": out}


def _stage_ingest(ctx: _Ctx) -> dict:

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


def _ingest_folder(ctx: _Ctx, src: ImageFolderSource, skip_bad: bool) -> dict:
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


def _ingest_sensors(ctx: _Ctx, src: SensorFileSource, skip_bad: bool) -> dict:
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


def _sun_kind(arc: Archive, site: str, inst: str, override: str | None) -> str:
    if override:
        return override
    cfg = arc.instrument_config(site, inst)
    return "tsi" if cfg is not None and cfg.kind == "tsi" else "hdr"


def _stage_calibrate(ctx: _Ctx) -> dict:
    """Refit when due (:func:`skycast.camera.refresh.recalibration_due`: no calibration, the
    newest is ``refresh_days`` old, or drift of the stored model on the day's sun detections,
    seed section 3.6.4)."""
    from skycast.camera.refresh import recalibration_due
    from skycast.camera.solar import solar_day_labels
    from skycast.camera.track import MIN_TRACK_POINTS
    from skycast.storage.calibrations import list_calibrations, load_calibration
    from skycast.tasks.calibrate import detect_sun_window_fn, fit_and_store_fn, image_circle_fn

    opt = ctx.site.options.calibrate
    site_cfg = Archive(ctx.archive, "r").site_config(ctx.site.id)
    d0, d1 = ctx.utc_dates()

    def one(inst: str) -> dict:
        arc = Archive(ctx.archive, "r")
        icfg = arc.instrument_config(ctx.site.id, inst)
        kind = _sun_kind(arc, ctx.site.id, inst, opt.kind)
        if kind == "tsi":
            return {"status": "skipped", "reason": "shadowband camera: the sun is never "
                    "in view, so there is no sun track to fit"}
        if site_cfg is None or icfg is None:
            return {"status": "skipped", "reason": "no site or instrument config stored"}
        recs = [r for r in detect_sun_window_fn(ctx.archive, ctx.site.id, inst, d0, d1,
                                                kind=kind)
                if solar_day_labels(pd.DatetimeIndex([pd.Timestamp(r["time_utc"])]),
                                    site_cfg.longitude)[0] == ctx.day]
        cals = list_calibrations(arc, ctx.site.id, inst)
        model = ref = None
        if cals and opt.drift_check and len(recs) >= MIN_TRACK_POINTS:
            last = pd.Timestamp(max(r["time_utc"] for r in recs))
            model, entry = load_calibration(arc, ctx.site.id, inst, at=last)
            ref = entry["metrics"].get("rmse_px")
        due = recalibration_due(
            ctx.day, ctx.start, newest_valid_from=cals[-1]["valid_from"] if cals else None,
            refresh_days=opt.refresh_days, drift_check=opt.drift_check, model=model,
            reference_rmse_px=ref, sun_times=[r["time_utc"] for r in recs],
            sun_x_px=[r["x_px"] for r in recs], sun_y_px=[r["y_px"] for r in recs],
            latitude=site_cfg.latitude, longitude=site_cfg.longitude,
            altitude_m=site_cfg.altitude_m, image_size=icfg.image_size)
        if due is None:
            return {"status": "current", "calibration_id": cals[-1].get("id")}
        try:
            circle = image_circle_fn(ctx.archive, ctx.site.id, inst, d0, d1)
            res = fit_and_store_fn(ctx.archive, ctx.site.id, inst, recs,
                                   projection=icfg.projection, image_size=icfg.image_size,
                                   mirrored=icfg.mirrored, latitude=site_cfg.latitude,
                                   longitude=site_cfg.longitude, altitude=site_cfg.altitude_m,
                                   valid_from=ctx.start.tz_localize("UTC").isoformat(),
                                   source=f"nightly sun detections of solar day {ctx.day}",
                                   circle=circle)
        except BadInputError as exc:  # a cloudy day: too few sun detections
            ctx.log.warning("site %s day %s %s: calibration due (%s) but not possible: %s",
                            ctx.site.id, ctx.day, inst, due, exc)
            return {"status": "due, not possible", "due": due, "reason": str(exc)}
        return {"status": "refitted", "due": due, "calibration_id": res["calibration_id"],
                "rmse_px": res["rmse_px"], "n_points": res["n_points"]}

    return _per_instrument(ctx, ctx.instruments(), one, groups=("calibrations",))


def _stage_detect(ctx: _Ctx) -> dict:
    from skycast.tasks.detect import build_csl, detect_slots, finish_detect, plan_detect

    opt = ctx.site.options.detect
    end_day = (ctx.end - pd.Timedelta(days=1)).isoformat()  # plan_detect adds one day

    def one(inst: str) -> dict:
        r: dict[str, Any] = {}
        if opt.csl_refresh:
            try:
                r["csl"] = build_csl(ctx.archive, ctx.site.id, inst, ctx.start_iso, end_day)
            except BadInputError as exc:
                ctx.log.warning("site %s day %s %s: clear-sky library not refreshed: %s",
                                ctx.site.id, ctx.day, inst, exc)
                r["csl"] = {"status": "not refreshed", "reason": str(exc)}
        plan = plan_detect(ctx.archive, ctx.site.id, inst, ctx.start_iso, end_day,
                           method=opt.method, block_size=opt.block_size)
        n = sum(detect_slots(ctx.archive, ctx.site.id, inst, b, method=plan["method"])
                ["written"] for b in plan["blocks"])
        fin = finish_detect(ctx.archive, ctx.site.id, inst, method=plan["method"])
        r.update({"method": plan["method"], "written": n, "csl_version": fin["csl_version"],
                  "calibration_id": fin["calibration_id"]})
        if fin.get("truth_assisted"):  # sky mask from a calibration seeded from truth
            r["truth_assisted"] = fin["truth_assisted"]
        return r

    return _per_instrument(ctx, ctx.instruments(), one,
                           groups=("products", "products/cloud_class", "products/csl"))


def _camera_source(arc: Archive, site: str, inst: str, camera: str = "auto") -> str | None:
    """The camera source a stage maps images with (:func:`skycast.storage.cameras.camera_for`):
    the stored calibration, else the instrument config's nominal camera (``auto``), or what
    the config names; None when there is none (never the twin's truth unless named)."""
    from skycast.storage.cameras import camera_for

    try:
        return camera_for(arc, site, inst, camera).source
    except BadInputError:
        return None


def _stage_motion(ctx: _Ctx) -> dict:
    from skycast.motion.interface import DEFAULT_METHOD
    from skycast.tasks.motion import (
        block_heights,
        estimate_block,
        finish_motion,
        heights_source,
        plan_motion,
    )

    opt = ctx.site.options.motion
    method = opt.method or DEFAULT_METHOD

    def one(inst: str) -> dict:
        arc = Archive(ctx.archive, "r")
        camera = _camera_source(arc, ctx.site.id, inst, opt.camera)
        if camera is None:
            return _skipped(ctx, "motion", inst, "no calibration and no nominal camera (motion "
                            "maps the image onto the cloud plane with the camera model): run "
                            "`skycast calibrate`")
        try:
            blocks = plan_motion(ctx.archive, ctx.site.id, inst, ctx.start_iso, ctx.last_iso,
                                 block_size=opt.block_size)
            hs = block_heights(arc, ctx.site.id, blocks, opt.height_m)
        except BadInputError as exc:
            return _skipped(ctx, "motion", inst, str(exc))
        recs = [r for b, (h, _) in zip(blocks, hs, strict=True)
                for r in estimate_block(ctx.archive, ctx.site.id, inst, b, method=method,
                                        height_m=h, camera=camera)]
        return {**finish_motion(ctx.archive, ctx.site.id, inst, recs, method=method,
                                height_m=hs[0][0], height_source=heights_source(hs),
                                camera=camera),
                "camera": camera}

    return _per_instrument(ctx, ctx.instruments(), one, groups=("products", "products/motion"))


def _stage_height(ctx: _Ctx) -> dict:
    """Stereo cloud heights (seed chapter 5) of each configured pair in the solar day."""
    from skycast.errors import SkycastError
    from skycast.storage.heights import stored_times
    from skycast.storage.stereo import load_pair
    from skycast.tasks.height import pair_times, stereo_once, write_heights_records

    opt = ctx.site.options.height
    if not opt.pairs:
        ctx.log.warning("site %s day %s: height skipped: no stereo pair configured "
                        "(options.height.pairs)", ctx.site.id, ctx.day)
        return {"status": "skipped", "reason": "no stereo pair configured"}
    out: dict[str, Any] = {}
    t0, t1 = ctx.start.tz_localize("UTC"), ctx.end.tz_localize("UTC")
    for rel in opt.pairs:
        pair_path = resolve_path(rel, ctx.configs_dir)
        pair, site, _ = load_pair(pair_path, configs_dir=ctx.configs_dir, archive=ctx.archive)
        try:
            from skycast.height.pair_config import pair_truth_assisted
            from skycast.truth import truth_product_name

            done = {pd.Timestamp(t) for t in stored_times(
                Archive(ctx.archive, "r"), site.id,
                truth_product_name(pair.id, pair_truth_assisted(pair)))}
        except (KeyError, SkycastError):
            done = set()
        times: list[pd.Timestamp] = []
        for d in sorted(set(ctx.utc_dates())):
            times += [pd.Timestamp(t) for t in pair_times(pair_path, d, archive=ctx.archive,
                                                          configs_dir=ctx.configs_dir)]
        times = [t for t in times if t0 <= t < t1]
        if opt.every_s:
            keep, last = [], None
            for t in times:
                if last is None or (t - last).total_seconds() >= opt.every_s:
                    keep.append(t)
                    last = t
            times = keep
        recs, failed = [], []
        for t in times:
            if t in done or t.tz_convert(None) in done:
                continue
            try:
                recs.append(stereo_once(pair_path, t.isoformat(), archive=ctx.archive,
                                        configs_dir=ctx.configs_dir, method=opt.method))
            except SkycastError as exc:
                failed.append({"time": t.isoformat(), "reason": str(exc)})
        if failed:
            ctx.log.warning("site %s day %s pair %s: %d of %d heights failed; first: %s",
                            ctx.site.id, ctx.day, pair.id, len(failed), len(times),
                            failed[0]["reason"])
        res = write_heights_records(ctx.archive, pair_path, recs, configs_dir=ctx.configs_dir,
                                    method=opt.method, images_archive=ctx.archive)
        out[pair.id] = {**res, "times": len(times), "failed": failed[:5],
                        "n_failed": len(failed)}
    return out


def _forecast_instruments(ctx: _Ctx) -> list[str]:
    opt = ctx.site.options.forecast
    if opt.instruments is not None:
        return list(opt.instruments)
    arc = Archive(ctx.archive, "r")
    out = []
    for inst in ctx.instruments():
        cfg = arc.instrument_config(ctx.site.id, inst)
        if cfg is None or cfg.kind != "tsi":  # the shadowband hides the sun's line of sight
            out.append(inst)
    return out


def _stage_forecast(ctx: _Ctx) -> dict:
    """Shadow ray-tracing forecasts (seed chapter 6) of every issue time in the solar day, per
    camera, into ``forecast/<instrument>``."""
    from skycast.tasks.forecast import run_forecast_local
    from skycast.tasks.forecast_inputs import open_product

    opt = ctx.site.options.forecast
    if opt.domain is None:
        ctx.log.warning("site %s day %s: forecast skipped: no domain configured "
                        "(options.forecast.domain)", ctx.site.id, ctx.day)
        return {"status": "skipped", "reason": "no forecast domain configured"}

    def one(inst: str) -> dict:
        arc = Archive(ctx.archive, "r")
        if open_product(arc, ctx.site.id, f"cloud_class/{inst}") is None:
            return _skipped(ctx, "forecast", inst, f"no cloud_class/{inst} product")
        camera = _camera_source(arc, ctx.site.id, inst, opt.camera)
        if camera is None:
            return _skipped(ctx, "forecast", inst, "no calibration and no nominal camera (the "
                            "forecast maps the cloud classes onto the cloud plane with the "
                            "camera model): run `skycast calibrate`")
        try:
            return run_forecast_local(ctx.archive, ctx.site.id, inst,
                                      resolve_path(opt.domain, ctx.configs_dir)
                                      if opt.domain.endswith((".yaml", ".yml")) else opt.domain,
                                      start=ctx.start_iso, end=ctx.last_iso,
                                      issue_every_s=opt.issue_every_s, camera=camera,
                                      classes=opt.classes, height=opt.height,
                                      keep_other_issues=True,  # the other days stay
                                      **({"method": opt.method} if opt.method else {}))
        except BadInputError as exc:
            return _skipped(ctx, "forecast", inst, str(exc))

    return _per_instrument(ctx, _forecast_instruments(ctx), one,
                           groups=("products", "products/forecast"))


def _stage_verify(ctx: _Ctx) -> dict:
    """Verification (seed chapter 6) of the day's stored forecasts against the sensors:
    ``forecast/<instrument>`` of the forecast stage (clear-sky index against persistence, by
    sky condition) and, when configured, a product named by ``options.verify.product``."""
    from skycast.tasks.forecast import product_name
    from skycast.tasks.forecast_eval import evaluate_forecast
    from skycast.tasks.forecast_inputs import open_product
    from skycast.tasks.verify import verify_forecast_fn
    from skycast.truth import truth_assisted

    opt = ctx.site.options.verify
    fo = ctx.site.options.forecast
    assisted = truth_assisted(camera=fo.camera, classes=fo.classes, height=fo.height)
    arc = Archive(ctx.archive, "r")
    made = ((ctx.results.get("forecast") or {}).get("result") or {})

    def product_of(inst: str) -> str:  # what the forecast stage wrote (a *_truth name when
        rec = made.get(inst)           # its inputs came from truth), else the configured name
        return rec["product"] if isinstance(rec, dict) and rec.get("product") else \
            product_name(inst, assisted)

    cubes = [i for i in ctx.instruments()
             if open_product(arc, ctx.site.id, product_of(i)) is not None]
    if cubes and opt.product == "forecast":
        out: dict[str, Any] = {}
        for inst in cubes:
            try:
                ev = evaluate_forecast(ctx.archive, ctx.site.id, inst, ctx.start_iso,
                                       ctx.last_iso, variable="kt",
                                       product=product_of(inst))
                out[inst] = {"n_issue_times": ev.get("n_issue_times"),
                             **({"truth_assisted": ev["truth_assisted"]}
                                if ev.get("truth_assisted") else {}),
                             "skill_rmse": {str(r["horizon_s"]): r.get("skill")
                                            for r in ev.get("horizons", [])
                                            if r.get("horizon_s") in (300, 600, 900)}}
            except BadInputError as exc:
                ctx.log.warning("site %s day %s %s: verify skipped: %s", ctx.site.id,
                                ctx.day, inst, exc)
                out[inst] = {"status": "skipped", "reason": str(exc)}
        return out
    if not arc._has(f"{ctx.site.id}/products/{opt.product}"):
        msg = (f"no forecast product {opt.product!r} to verify (the forecast stage is "
               f"{'available' if stage_available('forecast') else 'NOT AVAILABLE'})")
        ctx.log.warning("site %s day %s: verify skipped: %s", ctx.site.id, ctx.day, msg)
        return {"status": "skipped", "reason": msg}
    d0, d1 = ctx.utc_dates()
    return verify_forecast_fn(ctx.archive, ctx.site.id, d0, d1, product=opt.product,
                              variable=opt.variable, reference=opt.reference,
                              network=opt.network)


def _stage_report(ctx: _Ctx) -> dict:
    return {"markdown": report_markdown(ctx.site.id, ctx.day, ctx.results)}


def report_markdown(site: str, day: str, results: dict[str, dict]) -> str:
    """The site-day report: one line per stage with its status, then each stage's details."""
    lines = [f"# skycast nightly: {site}, solar day {day}", "", "| stage | status | seconds |",
             "| --- | --- | --- |"]
    for stage, r in results.items():
        if stage == "report":
            continue
        lines.append(f"| {stage} | {r.get('status')} | {r.get('seconds', '')} |")
    for stage, r in results.items():
        if stage == "report" or not r.get("result"):
            continue
        assisted = _assisted_in(r["result"])
        lines += ["", f"## {stage}" + (" (TRUTH-ASSISTED)" if assisted else ""), ""]
        if assisted:
            from skycast.truth import truth_sentence

            lines += [f"truth_assisted: {assisted}. {truth_sentence(assisted)}", ""]
        lines += ["```json",
                  json.dumps(r["result"], indent=1, sort_keys=True, default=str), "```"]
    return "\n".join(lines) + "\n"


def _assisted_in(result: Any) -> list[str]:
    """The ``truth_assisted`` keys anywhere in a stage's JSON result, sorted."""
    found: set[str] = set()
    if isinstance(result, dict):
        for k, v in result.items():
            if k == "truth_assisted" and isinstance(v, list):
                found |= {str(x) for x in v}
            else:
                found |= set(_assisted_in(v))
    elif isinstance(result, list):
        for v in result:
            found |= set(_assisted_in(v))
    return sorted(found)


STAGE_FUNCS: dict[str, Callable[[_Ctx], dict]] = {
    "ingest": _stage_ingest, "calibrate": _stage_calibrate, "detect": _stage_detect,
    "motion": _stage_motion, "height": _stage_height, "forecast": _stage_forecast,
    "verify": _stage_verify,
    "report": _stage_report,
}


def _options_of(site: NightlySite, stage: str) -> dict:
    opts = site.options.model_dump(mode="json")
    return opts.get(stage, {})


