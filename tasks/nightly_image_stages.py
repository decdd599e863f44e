"""The nightly run's image stages (:mod:`skycast.tasks.nightly_stages`): calibrate (refit when
due, seed section 3.6.4), detect (seed section 4.2) and motion (seed section 4.3), each per
instrument on the config's threads through the stage's own task functions."""

from __future__ import annotations

from typing import Any

import pandas as pd

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.tasks.nightly_context import (
    StageContext,
    camera_source,
    contiguous_parts,
    part_count,
    per_instrument,
    per_instrument_then,
    skipped,
)

__all__ = ["stage_calibrate", "stage_detect", "stage_motion"]

def _sun_kind(arc: Archive, site: str, inst: str, override: str | None) -> str:
    if override:
        return override
    cfg = arc.instrument_config(site, inst)
    return "tsi" if cfg is not None and cfg.kind == "tsi" else "hdr"


def stage_calibrate(ctx: StageContext) -> dict:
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
            return {"status": "not applicable", "reason": "shadowband camera: the sun is "
                    "never in view, so there is no sun track to fit (its nominal camera "
                    "maps its images)"}
        if site_cfg is None or icfg is None:
            return {"status": "skipped", "reason": "no site or instrument config stored"}
        recs = [r for r in detect_sun_window_fn(ctx.archive, ctx.site.id, inst, d0, d1,
                                                kind=kind)
                if solar_day_labels(pd.DatetimeIndex([pd.Timestamp(r["time_utc"])]),
                                    site_cfg.longitude)[0] == ctx.day]
        cals = list_calibrations(arc, ctx.site.id, inst)
        model = ref = None
        # a calibration seeded from the twin's truth that the decision rests on marks it
        seeded = sorted(cals[-1].get("truth_assisted") or ()) if cals else []
        if cals and opt.drift_check and len(recs) >= MIN_TRACK_POINTS:
            last = pd.Timestamp(max(r["time_utc"] for r in recs))
            model, entry = load_calibration(arc, ctx.site.id, inst, at=last)
            ref = entry["metrics"].get("rmse_px")
            seeded = sorted(set(seeded) | set(entry.get("truth_assisted") or ()))
        mark = {"truth_assisted": seeded} if seeded else {}
        due = recalibration_due(
            ctx.day, ctx.start, newest_valid_from=cals[-1]["valid_from"] if cals else None,
            refresh_days=opt.refresh_days, drift_check=opt.drift_check, model=model,
            reference_rmse_px=ref, sun_times=[r["time_utc"] for r in recs],
            sun_x_px=[r["x_px"] for r in recs], sun_y_px=[r["y_px"] for r in recs],
            latitude=site_cfg.latitude, longitude=site_cfg.longitude,
            altitude_m=site_cfg.altitude_m, image_size=icfg.image_size)
        if due is None:
            return {"status": "current", "calibration_id": cals[-1].get("id"), **mark}
        try:
            circle = image_circle_fn(ctx.archive, ctx.site.id, inst, d0, d1)
            res = fit_and_store_fn(ctx.archive, ctx.site.id, inst, recs,
                                   projection=icfg.projection, image_size=icfg.image_size,
                                   mirrored=icfg.mirrored, latitude=site_cfg.latitude,
                                   longitude=site_cfg.longitude, altitude=site_cfg.altitude_m,
                                   valid_from=ctx.start_utc.isoformat(),
                                   source=f"nightly sun detections of solar day {ctx.day}",
                                   circle=circle)
        except BadInputError as exc:  # a cloudy day: too few sun detections
            ctx.log.warning("site %s day %s %s: calibration due (%s) but not possible: %s",
                            ctx.site.id, ctx.day, inst, due, exc)
            return {"status": "due, not possible", "due": due, "reason": str(exc), **mark}
        # the refit is the day's sun detections alone (a blind calibration); the answer is
        # marked where the decision to refit (``due``) compared them with a seeded model
        return {"status": "refitted", "due": due, "calibration_id": res["calibration_id"],
                "rmse_px": res["rmse_px"], "n_points": res["n_points"], **mark}

    return per_instrument(ctx, ctx.instruments(), one, groups=("calibrations",))


def stage_detect(ctx: StageContext) -> dict:
    """Cloud detection (seed section 4.2) of each instrument: its clear-sky library refreshed
    and its product planned, then its blocks of images detected in contiguous parts
    (:func:`~skycast.tasks.nightly_context.part_count`), ``threads`` at once (the cameras'
    parts share the workers; each block is its own commit, as on a
    cluster, :func:`skycast.tasks.detect.detect_slots`), then each product finished."""
    from skycast.tasks.detect import build_csl, detect_slots, finish_detect, plan_detect

    opt = ctx.site.options.detect
    end_day = (ctx.end - pd.Timedelta(days=1)).isoformat()  # plan_detect adds one day
    groups = ("products", "products/cloud_class", "products/csl")
    instruments = ctx.instruments()

    def prepare(inst: str) -> dict:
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
        if plan["n_images"] == 0:  # nothing to detect is a gap, not a success
            return {"result": {**r, **skipped(ctx, "detect", inst, "no images of this "
                                              f"instrument in the window {ctx.start_iso} .. "
                                              f"{end_day}")}}
        return {"result": r, "method": plan["method"], "blocks": plan["blocks"]}

    def split(inst: str, p: dict) -> dict[str, tuple[str, list]]:
        if "blocks" not in p:
            return {}
        return {f"{inst}#{k}": (p["method"], blocks)
                for k, blocks in enumerate(contiguous_parts(p["blocks"], part_count(ctx)))}

    def detect_part(key: str, part: tuple[str, list]) -> int:
        inst = key.rsplit("#", 1)[0]
        method, blocks = part
        return sum(detect_slots(ctx.archive, ctx.site.id, inst, b, method=method)["written"]
                   for b in blocks)

    # each camera's parts start once its own library and plan are done
    preps, written = per_instrument_then(ctx, instruments, prepare, split, detect_part,
                                         groups=groups)
    todo = {inst: p for inst, p in preps.items() if "blocks" in p}

    def finish(inst: str) -> dict:
        p = todo[inst]
        fin = finish_detect(ctx.archive, ctx.site.id, inst, method=p["method"],
                            start=ctx.start_iso)
        r = dict(p["result"])
        r.update({"method": p["method"],
                  "written": sum(v for k, v in written.items() if k.rsplit("#", 1)[0] == inst),
                  "csl_version": fin["csl_version"], "calibration_id": fin["calibration_id"],
                  "product": fin["product"]})
        if fin.get("truth_assisted"):  # sky mask from a calibration seeded from truth:
            r["truth_assisted"] = fin["truth_assisted"]  # cloud_class/<inst>_truth
        return r

    done = per_instrument(ctx, list(todo), finish, groups=groups)
    return {inst: done[inst] if inst in done else preps[inst]["result"]
            for inst in instruments}


def stage_motion(ctx: StageContext) -> dict:
    """Cloud motion (seed section 4.3) of each instrument: its blocks of image pairs estimated
    in contiguous parts (:func:`~skycast.tasks.nightly_context.part_count`), ``threads`` at
    once (the three cameras' parts share the workers, so a smaller camera leaves no worker
    idle; each part splits the layers of its pairs, :func:`skycast.tasks.motion.
    attach_layers`), then each instrument's records filtered, split into
    layers and written (:func:`skycast.tasks.motion.finish_motion`) as one product. The records
    are joined in time order, so the product does not depend on the parts."""
    from skycast.motion.interface import DEFAULT_METHOD
    from skycast.tasks.motion import (
        attach_layers,
        block_heights,
        estimate_block,
        finish_motion,
        heights_source,
        plan_motion,
    )

    opt = ctx.site.options.motion
    method = opt.method or DEFAULT_METHOD
    arc = Archive(ctx.archive, "r")
    plans: dict[str, dict] = {}
    out: dict[str, dict] = {}
    instruments = ctx.instruments()
    for inst in instruments:
        camera = camera_source(arc, ctx.site.id, inst, opt.camera)
        if camera is None:
            out[inst] = skipped(ctx, "motion", inst, "no calibration and no nominal camera "
                                "(motion maps the image onto the cloud plane with the camera "
                                "model): run `skycast calibrate`")
            continue
        try:
            blocks = plan_motion(ctx.archive, ctx.site.id, inst, ctx.start_iso, ctx.last_iso,
                                 block_size=opt.block_size)
            hs = block_heights(arc, ctx.site.id, blocks, opt.height_m)
        except BadInputError as exc:
            out[inst] = skipped(ctx, "motion", inst, str(exc))
            continue
        plans[inst] = {"camera": camera, "blocks": blocks, "hs": hs,
                       "parts": contiguous_parts(list(range(len(blocks))), part_count(ctx))}
    keys = [f"{inst}#{k}" for inst, p in plans.items() for k in range(len(p["parts"]))]

    def estimate(key: str) -> list[dict]:
        inst, k = key.rsplit("#", 1)
        p = plans[inst]
        recs = [r for b in p["parts"][int(k)]
                for r in estimate_block(ctx.archive, ctx.site.id, inst, p["blocks"][b],
                                        method=method, height_m=p["hs"][b][0],
                                        camera=p["camera"])]
        return attach_layers(recs, first=int(k) == 0)

    recs = per_instrument(ctx, keys, estimate)

    def finish(inst: str, mine: list[dict]) -> dict:
        p = plans[inst]
        return {**finish_motion(ctx.archive, ctx.site.id, inst, mine, method=method,
                                height_m=p["hs"][0][0], height_source=heights_source(p["hs"]),
                                camera=p["camera"]),
                "camera": p["camera"]}

    mine = {inst: [r for k in range(len(p["parts"])) for r in recs[f"{inst}#{k}"]]
            for inst, p in plans.items()}
    del recs
    done = per_instrument(ctx, list(plans), finish, groups=("products", "products/motion"),
                          payloads=mine)
    return {inst: out[inst] if inst in out else done[inst] for inst in instruments
            if inst in out or inst in done}
