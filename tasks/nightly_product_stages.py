"""The nightly run's product stages (:mod:`skycast.tasks.nightly_stages`): stereo heights (seed
chapter 5), forecasts (chapter 6) and their verification, through the stage's own task
functions."""

from __future__ import annotations

from typing import Any

import pandas as pd

from skycast.errors import BadInputError, SkycastError
from skycast.storage.archive import Archive
from skycast.tasks.nightly_context import (
    StageContext,
    camera_source,
    contiguous_parts,
    part_count,
    per_instrument,
    resolve_path,
    skipped,
    stage_available,
)
from skycast.times import to_naive_utc_timestamp

__all__ = ["stage_height", "stage_forecast", "stage_verify"]

def stage_height(ctx: StageContext) -> dict:
    """Stereo cloud heights (seed chapter 5) of each configured pair in the solar day (its
    times in contiguous parts, ``threads`` at once, :func:`per_instrument`; the records are
    joined in time order, so the product does not depend on the parts)."""
    from skycast.storage.heights import stored_times
    from skycast.storage.stereo import load_pair, reading_session
    from skycast.tasks.height import (
        pair_times,
        stereo_once,
        working_size_defaults,
        write_heights_records,
    )

    opt = ctx.site.options.height
    if not opt.pairs:
        ctx.log.warning("site %s day %s: height skipped: no stereo pair configured "
                        "(options.height.pairs)", ctx.site.id, ctx.day)
        return {"status": "skipped", "reason": "no stereo pair configured"}
    out: dict[str, Any] = {}
    t0, t1 = ctx.start_utc, ctx.end_utc
    for rel in opt.pairs:
        pair_path = resolve_path(rel, ctx.configs_dir)
        pair, site, _ = load_pair(pair_path, configs_dir=ctx.configs_dir, archive=ctx.archive)
        try:
            from skycast.height.pair_config import pair_truth_assisted
            from skycast.truth import truth_product_name

            arc = Archive(ctx.archive, "r")
            name = truth_product_name(pair.id, pair_truth_assisted(pair))
            # and the heights mapped through a calibration seeded from truth (<pair>_truth)
            names = sorted({name, truth_product_name(pair.id, ["calibration"])})
            done = {pd.Timestamp(t) for n in names for t in stored_times(arc, site.id, n)}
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
        defaults = working_size_defaults(opt.method or pair.method, opt.working_size_px)
        todo = [t for t in times if t not in done and to_naive_utc_timestamp(t) not in done]
        # the pair's times in contiguous parts (part_count), joined in order
        parts = {str(k): p for k, p in enumerate(contiguous_parts(todo, part_count(ctx)))}

        def part(key: str, pair_path: str = pair_path, parts: dict = parts,
                 defaults: dict = defaults) -> dict:
            recs, failed = [], []
            with reading_session():  # the archive opened once for the part's times
                for t in parts[key]:
                    try:
                        recs.append(stereo_once(pair_path, t.isoformat(), archive=ctx.archive,
                                                configs_dir=ctx.configs_dir, method=opt.method,
                                                defaults=defaults))
                    except SkycastError as exc:
                        failed.append({"time": t.isoformat(), "reason": str(exc)})
            return {"recs": recs, "failed": failed}

        done_parts = per_instrument(ctx, list(parts), part)
        recs = [r for k in parts for r in done_parts[k]["recs"]]
        failed = [f for k in parts for f in done_parts[k]["failed"]]
        if failed:
            ctx.log.warning("site %s day %s pair %s: %d of %d heights failed; first: %s",
                            ctx.site.id, ctx.day, pair.id, len(failed), len(times),
                            failed[0]["reason"])
        res = write_heights_records(ctx.archive, pair_path, recs, configs_dir=ctx.configs_dir,
                                    method=opt.method, images_archive=ctx.archive)
        out[pair.id] = {**res, "times": len(times), "failed": failed[:5],
                        "n_failed": len(failed)}
    return out


def _forecast_instruments(ctx: StageContext) -> list[str]:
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


def stage_forecast(ctx: StageContext) -> dict:
    """Shadow ray-tracing forecasts (seed chapter 6) of every issue time in the solar day, per
    camera, into ``forecast/<instrument>``."""
    from skycast.tasks.forecast_inputs import class_product, open_product
    from skycast.tasks.forecast_run import run_forecast_local

    opt = ctx.site.options.forecast
    if opt.domain is None:
        ctx.log.warning("site %s day %s: forecast skipped: no domain configured "
                        "(options.forecast.domain)", ctx.site.id, ctx.day)
        return {"status": "skipped", "reason": "no forecast domain configured"}

    def one(inst: str) -> dict:
        arc = Archive(ctx.archive, "r")
        # cloud_class/<inst>, or its _truth form (detected through a seeded calibration)
        if open_product(arc, ctx.site.id, class_product(arc, ctx.site.id, inst,
                                                        truth=True)) is None:
            return skipped(ctx, "forecast", inst, f"no cloud_class/{inst} product")
        camera = camera_source(arc, ctx.site.id, inst, opt.camera)
        if camera is None:
            return skipped(ctx, "forecast", inst, "no calibration and no nominal camera (the "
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
            return skipped(ctx, "forecast", inst, str(exc))

    return per_instrument(ctx, _forecast_instruments(ctx), one,
                           groups=("products", "products/forecast"))


def stage_verify(ctx: StageContext) -> dict:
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
        def one(inst: str, product: str) -> dict:
            try:
                ev = evaluate_forecast(ctx.archive, ctx.site.id, inst, ctx.start_iso,
                                       ctx.last_iso, variable="kt", product=product)
            except BadInputError as exc:
                ctx.log.warning("site %s day %s %s: verify skipped: %s", ctx.site.id,
                                ctx.day, inst, exc)
                return {"status": "skipped", "reason": str(exc)}
            return {"n_issue_times": ev.get("n_issue_times"),
                    **({"truth_assisted": ev["truth_assisted"]}
                       if ev.get("truth_assisted") else {}),
                    "skill_rmse": {str(r["horizon_s"]): r.get("skill")
                                   for r in ev.get("horizons", [])
                                   if r.get("horizon_s") in (300, 600, 900)}}

        # each camera's verification is its own product and commit: the cameras at once
        return per_instrument(ctx, cubes, one, groups=("products",
                                                       "products/forecast_verification"),
                              payloads={inst: product_of(inst) for inst in cubes})
    if not arc._has(f"{ctx.site.id}/products/{opt.product}"):
        msg = (f"no forecast product {opt.product!r} to verify (the forecast stage is "
               f"{'available' if stage_available('forecast') else 'NOT AVAILABLE'})")
        ctx.log.warning("site %s day %s: verify skipped: %s", ctx.site.id, ctx.day, msg)
        return {"status": "skipped", "reason": msg}
    d0, d1 = ctx.utc_dates()
    return verify_forecast_fn(ctx.archive, ctx.site.id, d0, d1, product=opt.product,
                              variable=opt.variable, reference=opt.reference,
                              network=opt.network)
