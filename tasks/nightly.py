"""The nightly run's unit of work: one site and one solar day, its stages in order.

:func:`run_site_day` takes an archive URL, the nightly config (JSON text), a site id and a day
(never arrays), takes the site-day lock in the archive, and runs the stages
``ingest, calibrate, detect, motion, height, forecast, verify, report`` that were asked for,
each through the stage's own task functions. After each finished stage it commits a checkpoint
(``skycast.storage.nightly_state``) keyed by the stage's inputs, the code version and the
config hash, so a rerun after an interruption skips what is finished and does the rest. A stage
whose package is not part of this skycast is reported as not available and skipped (loudly: a
warning in the log and in the report), never pretended.

Stage modules decide the science; this module only orders them, chooses the windows (the
site's solar day) and records what happened.
"""

from __future__ import annotations

import logging
import threading
import time

import dask
import pandas as pd

from skycast import __version__
from skycast.config import config_hash
from skycast.errors import SkycastError
from skycast.nightly_config import STAGES, NightlyConfig, StageOptions, solar_day_window
from skycast.storage import nightly_state as state
from skycast.storage.archive import Archive
from skycast.tasks.nightly_context import (
    UNAVAILABLE_MODULES,
    StageContext,
    options_of,
    resolve_path,
    sha,
    site_longitude,
    stage_available,
)
from skycast.tasks.nightly_ingest import ingest_inputs
from skycast.tasks.nightly_report import report_markdown
from skycast.tasks.nightly_stages import STAGE_FUNCS
from skycast.times import to_naive_utc_timestamp

__all__ = ["run_site_day", "stage_available", "UNAVAILABLE_MODULES", "site_longitude",
           "resolve_path", "STAGE_FUNCS", "CONFLICT_RETRIES"]

# -- the unit of work ----------------------------------------------------------------------------

CONFLICT_RETRIES = 3
"""Times a stage is run again after its commit conflicted with another site-day's commit."""


def _run_stage(stage: str, ctx: StageContext) -> dict:
    """Run a stage; when its commit conflicted with a concurrent one (e.g. two twin sites
    both recording their scene in the root attributes) nothing was stored, so run it again."""
    for attempt in range(CONFLICT_RETRIES + 1):
        try:
            return STAGE_FUNCS[stage](ctx)
        except SkycastError as exc:
            if "changed by another writer" not in str(exc) or attempt == CONFLICT_RETRIES:
                raise
            ctx.log.warning("site %s day %s: %s: concurrent commit conflicted; running it "
                            "again (%d of %d)", ctx.site.id, ctx.day, stage, attempt + 1,
                            CONFLICT_RETRIES)
            time.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")  # pragma: no cover


class _Heartbeat:
    """Renews the site-day lock every ``every_s`` while a stage runs (a stage may take longer
    than the lock's staleness limit); state writes of the run hold ``self.lock`` so that a
    heartbeat never races a checkpoint. A lock taken over meanwhile stops the beats and is
    reported by the next checkpoint (which checks the owner)."""

    def __init__(self, archive: str, site: str, day: str, owner: dict, every_s: float,
                 log) -> None:
        self.archive, self.site, self.day, self.owner = archive, site, day, owner
        self.every_s, self.log = every_s, log
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name=f"skycast-heartbeat-{site}-{day}")

    def __enter__(self) -> _Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            try:
                with self.lock:
                    state.heartbeat(Archive(self.archive, "a"), self.site, self.day, self.owner)
            except state.SiteDayLockedError as exc:
                self.log.warning("site %s day %s: %s", self.site, self.day, exc)
                return
            except Exception as exc:  # noqa: BLE001 - a missed beat is retried at the next
                self.log.warning("site %s day %s: lock heartbeat failed (%s); retrying in "
                                 "%.0f s", self.site, self.day, exc, self.every_s)


PARALLEL_STAGES = {"calibrate", "detect", "motion", "height", "forecast"}
"""Stages whose instruments (or, for height, parts of the day) run at once (``threads``)."""

WORKER_MODULES = ("skycast.tasks.calibrate", "skycast.tasks.detect", "skycast.tasks.motion",
                  "skycast.tasks.height", "skycast.tasks.forecast", "skycast.detect.csl",
                  "skycast.detect.frame", "skycast.motion.ncc", "skycast.camera.solar",
                  "pvlib", "scipy.stats")
"""What an instrument worker process imports as it starts, beside the ingest stage: the stage
modules and what their functions import on first use (pvlib and scipy.stats, about 0.7 s)."""


def run_site_day(archive: str, config_json: str, site: str, day: str, *,
                 stages: list[str] | None = None, configs_dir: str | None = None,
                 logger: logging.Logger | logging.LoggerAdapter | None = None,
                 owner: dict | None = None) -> dict:
    """Run the stages of one site and solar day; returns what each stage did (JSON-able).

    Parameters
    ----------
    archive : archive URL
    config_json : the :class:`~skycast.nightly_config.NightlyConfig` as JSON text
    site, day : site id and solar day ``YYYY-MM-DD``
    stages : subset of :data:`~skycast.nightly_config.STAGES` (default: the config's)
    configs_dir : folder relative config paths are read from (default: the packaged configs)

    Returns
    -------
    dict
        ``site``, ``day``, ``window`` (UTC start, end), ``stages`` (stage -> ``{status, key,
        seconds, result}``; status ``done``, ``resumed`` (finished by an earlier run),
        ``not available`` or ``skipped``), ``report`` (Markdown text) and ``lock_takeover``.
    """
    cfg = NightlyConfig.model_validate_json(config_json)
    scfg = cfg.site(site)
    log = logger or logging.getLogger("skycast.nightly")
    want = [s for s in STAGES if s in (stages or cfg.stages)]
    lon = site_longitude(archive, scfg, configs_dir)
    start, end = solar_day_window(day, lon)
    ctx = StageContext(archive, cfg, scfg, day, to_naive_utc_timestamp(start),
                       to_naive_utc_timestamp(end), configs_dir, log)
    owner = owner or state.new_owner()
    arc = Archive(archive, "a")
    arc._ensure_site_id(site)
    takeover = state.acquire_lock(arc, site, day, owner, stale_s=cfg.lock_stale_s)
    if takeover:
        log.warning("site %s day %s: took over a stale lock (%s)", site, day, takeover)
    # the site's part of the config; each stage's own options are in its inputs, so changing
    # one stage's options reruns that stage and those after it, not the ones before
    chash = config_hash(scfg.model_copy(update={"options": StageOptions()}))
    beat = _Heartbeat(archive, site, day, owner, min(cfg.lock_stale_s / 4.0, 300.0), log)
    try:
        # the site-day is the unit of work: the stages' own lazy array reads compute here, on
        # this process's threads, also on a Dask worker (there the default scheduler would be
        # the cluster: each read would become cluster tasks, and the task would secede from
        # the worker's thread slot, letting another site-day run beside it on the same slot)
        with beat, dask.config.set(scheduler="threads"):
            if cfg.threads > 1 and cfg.parallel == "processes" and set(want) & PARALLEL_STAGES:
                # the workers start (and import the stages' modules) while ingest runs here
                ctx.instrument_pool().start(WORKER_MODULES)
            _run_stages(ctx, want, scfg, chash, owner, beat)
    finally:
        ctx.close()
        try:
            state.release_lock(Archive(archive, "a"), site, day, owner)
        except SkycastError as exc:  # never hide the stage's own error behind this one
            log.warning("site %s day %s: lock not released: %s", site, day, exc)
    report = (ctx.results.get("report", {}).get("result") or {}).get("markdown") \
        or report_markdown(site, day, ctx.results)
    return {"site": site, "day": day, "window": [start.isoformat(), end.isoformat()],
            "stages": ctx.results, "report": report, "lock_takeover": takeover}


def _run_stages(ctx: StageContext, want: list[str], scfg, chash: str, owner: dict,
                beat: _Heartbeat) -> None:
    archive, site, day, log = ctx.archive, ctx.site.id, ctx.day, ctx.log
    prev_key = ""
    for stage in want:
        t0 = time.perf_counter()
        if not stage_available(stage) or stage not in STAGE_FUNCS:
            why = (f"{UNAVAILABLE_MODULES[stage]} is missing" if not stage_available(stage)
                   else "installed, but not yet wired into the nightly run")
            msg = f"stage {stage} is NOT AVAILABLE in this skycast ({why}): skipped"
            log.warning("site %s day %s: %s", site, day, msg)
            ctx.results[stage] = {"status": "not available", "reason": msg}
            continue
        inputs = {"upstream": prev_key, "options": options_of(scfg, stage)}
        if stage == "ingest":
            inputs.update(ingest_inputs(ctx))
        key = sha({"stage": stage, "site": site, "day": day, "inputs": inputs,
                    "code_version": __version__, "config_hash": chash})
        done = state.checkpoints(Archive(archive, "r"), site, day).get(stage)
        if done and done.get("key") == key:
            ctx.results[stage] = {"status": "resumed", "key": key,
                                  "result": done.get("result")}
            log.info("site %s day %s: %s already finished (checkpoint %s)", site, day,
                     stage, key)
            prev_key = key
            continue
        log.info("site %s day %s: %s", site, day, stage)
        result = _run_stage(stage, ctx)
        sec = round(time.perf_counter() - t0, 2)
        ctx.results[stage] = {"status": "done", "key": key, "seconds": sec,
                              "result": result}
        with beat.lock:
            state.record_checkpoint(Archive(archive, "a"), site, day, owner, stage, {
                "key": key, "inputs": inputs, "code_version": __version__,
                "config_hash": chash, "finished": pd.Timestamp.now("UTC").isoformat(),
                "seconds": sec, "result": result})
        prev_key = key
