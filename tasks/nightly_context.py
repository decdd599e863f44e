"""What every stage of the nightly run shares (``skycast.tasks.nightly``): the site-day
context, paths of the config, the stage-availability check, hashes of the inputs, and running a
stage's instruments on the config's threads. No stage is here (:mod:`skycast.tasks.nightly_stages`
names them)."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from skycast.errors import BadInputError, SkycastError
from skycast.nightly_config import NightlyConfig, NightlySite, TwinSource
from skycast.storage.archive import Archive
from skycast.times import to_utc_timestamp

__all__ = ["UNAVAILABLE_MODULES", "stage_available", "resolve_path", "sha", "file_digest",
           "StageContext", "site_longitude", "skipped", "per_instrument", "per_instrument_then",
           "contiguous_parts",
           "camera_source", "options_of"]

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


def sha(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def file_digest(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


@dataclass
class StageContext:
    """One site and solar day of the nightly run, as every stage function receives it: the
    archive URL, the config and the site's entry, the day's UTC window, the logger, and the
    results of the stages run so far (``results``)."""

    archive: str
    cfg: NightlyConfig
    site: NightlySite
    day: str
    start: pd.Timestamp  # UTC, naive (the archive's convention), inclusive
    end: pd.Timestamp  # exclusive
    configs_dir: str | None
    log: logging.Logger | logging.LoggerAdapter
    results: dict[str, dict] = field(default_factory=dict)
    _pool: Any = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict:
        # sent to an instrument's worker process: no pool, and a logger whose records the
        # worker returns to this one (:mod:`skycast.tasks.instrument_workers`)
        from skycast.tasks.instrument_workers import CHILD_LOGGER

        return {**self.__dict__, "_pool": None, "log": logging.getLogger(CHILD_LOGGER)}

    def instrument_pool(self) -> Any:
        """The site-day's worker processes (started at the first use, ``threads`` of them)."""
        if self._pool is None:
            from skycast.tasks.instrument_workers import InstrumentPool

            self._pool = InstrumentPool(self.cfg.threads, self.log)
        return self._pool

    def close(self) -> None:
        """Stop the site-day's worker processes, if any were started."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    @property
    def start_utc(self) -> pd.Timestamp:  # tz-aware
        return to_utc_timestamp(self.start, source="day start", timezone="UTC")

    @property
    def end_utc(self) -> pd.Timestamp:
        return to_utc_timestamp(self.end, source="day end", timezone="UTC")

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


def skipped(ctx: StageContext, stage: str, inst: str, reason: str) -> dict:
    """Log that ``stage`` skipped instrument ``inst`` and why; the stage's record of it."""
    ctx.log.warning("site %s day %s %s: %s skipped: %s", ctx.site.id, ctx.day, inst, stage,
                    reason)
    return {"status": "skipped", "reason": reason}


def per_instrument(ctx: StageContext, instruments: list[str], fn: Callable[..., Any], *,
                    groups: tuple[str, ...] = (), payloads: dict[str, Any] | None = None
                    ) -> dict:
    """``{instrument: fn(instrument)}`` in the given order, up to ``threads`` of the nightly
    config at once: in the site-day's worker processes (config ``parallel: processes``,
    :mod:`skycast.tasks.instrument_workers`) or on threads of this process (each instrument
    writes its own products in its own commits; the first exception is raised once all have
    finished). With ``payloads``, ``fn(instrument, payloads[instrument])``: a worker process
    is sent its own payload only, not the others'. ``groups`` (below the site) are created
    first, so that the instruments' first commits do not all create them and conflict."""
    n = min(ctx.cfg.threads, len(instruments))
    call = fn if payloads is None else (lambda inst: fn(inst, payloads[inst]))
    if n <= 1:
        return {inst: call(inst) for inst in instruments}
    with _groups_first(ctx, groups):
        if ctx.cfg.parallel == "processes":
            return ctx.instrument_pool().map(instruments, fn, payloads)
        return _on_threads(instruments, call, n)


@contextmanager
def _groups_first(ctx: StageContext, groups: tuple[str, ...]) -> Iterator[None]:
    """``groups`` (below the site) created before instruments write at once; those nothing was
    written below (also one left by an interrupted run) removed after, so the archive holds
    what a run on one thread leaves."""
    arc = Archive(ctx.archive, "a")
    arc._ensure_site_id(ctx.site.id)
    paths = [f"{ctx.site.id}/{g}" for g in groups]
    arc.ensure_groups(paths)
    try:
        yield
    finally:
        if paths:
            Archive(ctx.archive, "a").remove_empty_groups(paths)


def per_instrument_then(ctx: StageContext, instruments: list[str], prepare: Callable[[str], Any],
                        split: Callable[[str, Any], dict[str, Any]],
                        run_part: Callable[[str, Any], Any], *,
                        groups: tuple[str, ...] = ()) -> tuple[dict, dict]:
    """``prepare(instrument)`` for each instrument, then ``run_part(key, payload)`` for each of
    the parts ``split(instrument, prepared)`` names (``{key: payload}``, computed here);
    returns ``({instrument: prepared}, {key: part result})``.

    In worker processes (``parallel: processes``) an instrument's parts start as soon as its
    own preparation is done, beside the others' (:meth:`~skycast.tasks.instrument_workers.
    InstrumentPool.map_then`); otherwise all preparations run first, then all parts
    (:func:`per_instrument`). The results do not depend on which.
    """
    n = min(ctx.cfg.threads, len(instruments))
    if n > 1 and ctx.cfg.parallel == "processes":
        with _groups_first(ctx, groups):
            return ctx.instrument_pool().map_then(instruments, prepare, split, run_part)
    prepared = per_instrument(ctx, instruments, prepare, groups=groups)
    payloads = {k: v for inst in instruments for k, v in split(inst, prepared[inst]).items()}
    return prepared, per_instrument(ctx, list(payloads), run_part, groups=groups,
                                    payloads=payloads)


def part_count(ctx: StageContext) -> int:
    """How many contiguous parts a stage cuts an instrument's work into: one with
    ``threads: 1``, else ``threads * parts_per_thread`` of the nightly config (the workers take
    the parts in turn, so that a cheaper instrument or a quicker part leaves none idle long)."""
    t = ctx.cfg.threads
    return 1 if t <= 1 else t * ctx.cfg.parts_per_thread


def contiguous_parts(items: list, n: int) -> list[list]:
    """``items`` in ``min(n, len(items))`` contiguous parts of nearly equal length (at least
    one part, possibly empty), in order: joined, they are ``items``."""
    n = max(1, min(n, len(items)))
    return [items[k * len(items) // n:(k + 1) * len(items) // n] for k in range(n)]


def _on_threads(instruments: list[str], fn: Callable[[str], dict], n: int) -> dict:
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="skycast-stage") as ex:
        futs = {inst: ex.submit(fn, inst) for inst in instruments}
        return {inst: f.result() for inst, f in futs.items()}


def camera_source(arc: Archive, site: str, inst: str, camera: str = "auto") -> str | None:
    """The camera source a stage maps images with (:func:`skycast.storage.cameras.camera_for`):
    the stored calibration, else the instrument config's nominal camera (``auto``), or what
    the config names; None when there is none (never the twin's truth unless named)."""
    from skycast.storage.cameras import camera_for

    try:
        return camera_for(arc, site, inst, camera).source
    except BadInputError:
        return None


def options_of(site: NightlySite, stage: str) -> dict:
    opts = site.options.model_dump(mode="json")
    return opts.get(stage, {})
