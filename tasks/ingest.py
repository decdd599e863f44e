"""Ingestion tasks: one capture (a file or an exposure bracket) or one sensor file at a time.

The plain functions (``ingest_capture``, ``ingest_sensor_file``, ``plan_images``) take store URIs,
ids, file names, JSON configs and a share (fork) of the run they write into, never arrays, and
are what the Prefect tasks below wrap; the command line calls them directly for the local
engine. A run (all captures of one ``ingest images``, all files of one ``ingest sensors``) is one
transaction: :func:`plan_images` opens it, :func:`record_results` commits it or drops it.

Processing of one capture (seed chapter 2):

- 8-bit JPEG bracket: camera response recovered from the bracket and merged (Debevec and Malik
  1997; ``skycast.imaging.pipeline.process_jpeg_bracket``);
- raw Bayer bracket (``kind: usi``): dark (eq. 2.3) and flat (eqs. 2.2, 2.4) correction, HDR
  composite (sec. 2.5.5) within the instrument's ``linear_window``, demosaicing,
  colour-correction matrix (sec. 2.5.8) (``process_raw_bracket``); the dark and flat are
  files, or ``archive:dark`` / ``archive:flat``: the versioned references ``skycast
  characterise --archive`` stored, the version valid at the capture's time (its id is in the
  image's provenance);
- single 8-bit frame: stored unchanged (codes 0-255, ``scale_factor`` 1; not radiance);
- then ``skycast.imaging.encode.to_uint16`` and a tone-mapped preview
  (``skycast.imaging.tonemap.preview``), and one chunk-aligned archive write.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from skycast.config import InstrumentConfig, SensorNetworkConfig, SiteConfig, config_hash
from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.images import Capture, discover, read_capture, read_reference, stored_shape
from skycast.storage.readers import read_sensor_file
from skycast.storage.transactions import ArchiveFork, ArchiveRun
from skycast.tasks.lazy_tasks import lazy_tasks
from skycast.tasks.retries import transient_io_error
from skycast.times import to_utc_timestamp

__all__ = [
    "ImagePlan",
    "plan_images",
    "ingest_capture",
    "ingest_sensor_file",
    "ingest_sensor_files",
    "record_results",
]


@dataclass
class ImagePlan:
    """What an image ingest run will do, and the open run (transaction) it writes into.

    ``captures`` (with their slots) go to :func:`ingest_capture`, each with a fork of ``run``
    (``run.fork()``; one fork may serve captures ingested one after another in one process);
    :func:`record_results` merges the forks and commits, or drops the run on a bad capture.
    Nothing of the run is visible in the archive before that commit.
    """

    captures: list[dict]
    rejected: list[dict]
    shape: tuple[int, int]
    run: ArchiveRun | None = field(default=None, repr=False)
    site_id: str = ""
    instrument_id: str = ""
    first_new_slot: int = 0

    def fork(self) -> ArchiveFork:
        """A share of the run for one worker."""
        return self.run.fork()


def _preview_shape(h: int, w: int, longest: int) -> tuple[int, int]:
    s = longest / max(h, w)
    return max(1, round(h * s)), max(1, round(w * s))


def plan_images(
    archive_url: str,
    site: SiteConfig,
    instrument: InstrumentConfig,
    source: str | list[str],
    *,
    reduce: int = 1,
    skip_bad: bool = False,
    preview_longest: int = 512,
) -> ImagePlan:
    """Discover captures and open the run: the cube's new slots and rejected inputs, uncommitted.

    Runs in one process before the per-capture work. A capture time already in the cube keeps
    its slot; new times (later or earlier than the stored ones) get new slots. Nothing is
    visible in the archive until :func:`record_results` commits.
    """
    disc = discover(source, instrument, site, skip_bad=skip_bad)
    run = Archive(archive_url, "a").begin(f"ingest images {site.id}/{instrument.id}")
    arc = run.archive
    arc.ensure_site(site)
    h, w = stored_shape(instrument, reduce=reduce)
    rejected = [{"source": r.source, "reason": r.reason} for r in disc.rejected]
    first_new = len(arc.image_times(site.id, instrument.id))
    caps: list[dict] = []
    if disc.captures:
        slots = arc.ensure_image_cube(
            site.id, instrument, [c.time for c in disc.captures], height=h, width=w,
            preview_size=_preview_shape(h, w, preview_longest))
        for c, slot in zip(disc.captures, slots, strict=True):
            caps.append({"time": c.time.isoformat(), "files": [str(f) for f in c.files],
                         "exposure_times_s": list(c.exposure_times_s), "slot": int(slot)})
    for r in rejected:
        arc.quarantine(site.id, r["source"], r["reason"], kind="image")
    return ImagePlan(caps, rejected, (h, w), run=run, site_id=site.id,
                     instrument_id=instrument.id, first_new_slot=first_new)


@lru_cache(maxsize=8)
def _reference(path: str) -> np.ndarray:
    """Dark/flat references, read once per process."""
    return read_reference(path)


ARCHIVE_REFERENCE = "archive:"
"""Prefix of a dark/flat reference kept in an archive: ``archive:dark`` (or ``archive:flat``)
is the instrument's versioned reference in the archive being ingested into, valid at each
capture's time (``skycast characterise ... --archive``); ``archive:dark@URL`` reads another
archive."""


@lru_cache(maxsize=16)
def _reference_entries(url: str, site: str, instrument: str, kind: str) -> tuple:
    from skycast.storage.references import list_references

    return tuple(e["valid_from"] for e in list_references(url, site, instrument, kind))


@lru_cache(maxsize=4)
def _archive_reference(url: str, site: str, instrument: str, kind: str, valid_from: str):
    from skycast.storage.references import load_reference

    ds, entry = load_reference(url, site, instrument, kind, at=pd.Timestamp(valid_from))
    return ds, entry["id"]


def resolve_references(spec: str | None, kind: str, archive_url: str, site_id: str,
                       inst: InstrumentConfig, time: pd.Timestamp,
                       exposure_times_s) -> tuple[np.ndarray | None, str | None]:
    """The dark frames ((n, H, W) at the capture's exposure times) or flat map ((H, W)) an
    instrument config names, and the id of an archive reference used (None for files).

    Raises
    ------
    BadInputError
        No reference of that kind valid at ``time``, or a file that cannot be read.
    """
    if not spec:
        return None, None
    if not spec.startswith(ARCHIVE_REFERENCE):
        return _reference(spec), None
    body = spec[len(ARCHIVE_REFERENCE):]
    ref_kind, _, url = body.partition("@")
    ref_kind = ref_kind.strip() or kind
    url = url.strip() or archive_url
    t = to_utc_timestamp(time, source="time", timezone="UTC")
    starts = [v for v in _reference_entries(url, site_id, inst.id, ref_kind)
              if pd.Timestamp(v) <= t]
    if not starts:
        raise BadInputError(url, f"no {ref_kind} reference of {site_id}/{inst.id} valid at "
                            f"{t.isoformat()} ({kind}_reference: {spec})")
    ds, rid = _archive_reference(url, site_id, inst.id, ref_kind, starts[-1])
    if kind == "dark":
        from skycast.characterise.dark import dark_frames

        return dark_frames(ds["coef"].values, tuple(exposure_times_s) or (0.0,)), rid
    return ds["flat"].values.astype(np.float32), rid


def _process(frames: list[np.ndarray], capture: Capture, inst: InstrumentConfig,
             preview_shape: tuple[int, int], image_shape: tuple[int, int],
             references: tuple | None = None,
             ) -> tuple[np.ndarray, float, np.ndarray, str]:
    """Read the references the instrument names (files) unless given, then the science of
    :func:`skycast.imaging.pipeline.process_capture`."""
    from skycast.imaging.pipeline import process_capture

    dark = flat = None
    if inst.kind == "usi" or inst.bayer_pattern is not None:
        if references is not None:
            dark, flat = references
        else:
            dark = _reference(inst.dark_reference) if inst.dark_reference else None
            flat = _reference(inst.flat_reference) if inst.flat_reference else None
    return process_capture(frames, capture.exposure_times_s, inst, image_shape=image_shape,
                           preview_shape=preview_shape, dark=dark, flat=flat)


def ingest_capture(
    archive_url: str,
    site_id: str,
    instrument_json: str,
    capture: dict,
    *,
    fork: ArchiveFork | None = None,
    reduce: int = 1,
    overwrite: bool = False,
) -> dict:
    """Read, merge, encode and write one capture; skip it if the archive has it finished.

    Parameters
    ----------
    archive_url : str
    site_id : str
    instrument_json : str
        ``InstrumentConfig.model_dump_json()``.
    capture : dict
        ``{"time": iso, "files": [...], "exposure_times_s": [...]}`` (from :func:`plan_images`).
    fork : ArchiveFork, optional
        The run's share to write into (``plan.fork()``); without it the image is committed on
        its own (its slot must be stored already).

    Returns
    -------
    dict
        ``status`` (``written``, ``done`` (already in the archive) or ``bad``), ``time``,
        ``files``, ``reason`` (for ``bad``), ``method``, ``fork`` (hand it to
        :func:`record_results`).
    """
    inst = InstrumentConfig.model_validate_json(instrument_json)
    arc = Archive(archive_url, "a", fork=fork)
    t = pd.Timestamp(capture["time"])
    base = {"time": capture["time"], "files": capture["files"], "fork": fork}
    if not overwrite and arc.has_image(site_id, inst.id, t):
        return {**base, "status": "done"}
    cap = Capture(t, [Path(f) for f in capture["files"]],
                  tuple(capture.get("exposure_times_s") or ()))
    ref_ids = {}
    try:
        frames = read_capture(cap, inst, reduce=reduce)
        shape = arc.image_shape(site_id, inst.id)[:2]
        refs = None
        if inst.kind == "usi" or inst.bayer_pattern is not None:
            dark, ref_ids["dark"] = resolve_references(
                inst.dark_reference, "dark", archive_url, site_id, inst, t, cap.exposure_times_s)
            flat, ref_ids["flat"] = resolve_references(
                inst.flat_reference, "flat", archive_url, site_id, inst, t, cap.exposure_times_s)
            refs = (dark, flat)
        codes, scale, prev, method = _process(frames, cap, inst,
                                              arc.preview_shape(site_id, inst.id), shape, refs)
    except BadInputError as exc:
        return {**base, "status": "bad", "source": exc.source, "reason": exc.reason}
    arc.write_image(site_id, inst.id, t, codes, scale_factor=scale, preview=prev, provenance={
        "source_files": capture["files"], "instrument_config_hash": config_hash(inst),
        "method": method, "reduce": reduce,
        "exposure_times_s": list(cap.exposure_times_s),
        **{f"{k}_reference_id": v for k, v in ref_ids.items() if v}})
    return {**base, "status": "written", "method": method}


def ingest_sensor_file(
    archive_url: str,
    site_id: str,
    network_id: str,
    path: str,
    *,
    format: str = "auto",  # noqa: A002
    skip_bad: bool = False,
    network_json: str | None = None,
    options: dict[str, Any] | None = None,
    fork: ArchiveFork | None = None,
    site_json: str | None = None,
) -> dict:
    """Read one sensor file and merge it into ``/<site>/sensors/<network>``.

    The merge is one transaction (committed here), or goes into ``fork`` (a run's share, which
    the caller commits with the run).

    Returns
    -------
    dict
        ``status`` (``written``), ``path``, ``n_time``, ``n_station``, ``variables``,
        ``quarantined`` (number of notes), ``fork``.
    """
    net = SensorNetworkConfig.model_validate_json(network_json) if network_json else None
    ds = read_sensor_file(path, format=format, skip_bad=skip_bad, network=net, **(options or {}))
    n_q = len(ds.attrs.get("quarantine", []))
    arc = Archive(archive_url, "a", fork=fork)
    if site_json:  # the site's config, given to create (or add to) the site
        arc.ensure_site(SiteConfig.model_validate_json(site_json))
    arc.write_sensors(site_id, network_id, ds, provenance={
        "source_files": [str(path)], "format": ds.attrs.get("source_format"),
        **({"network_config_hash": config_hash(net)} if net else {})})
    return {"status": "written", "path": str(path), "n_time": int(ds.sizes["time"]),
            "n_station": int(ds.sizes["station"]), "variables": sorted(ds.data_vars),
            "quarantined": n_q, "fork": fork}


def ingest_sensor_files(archive_url: str, site_id: str, network_id: str, paths: list[str], *,
                        on_file: Any = None, **kw: Any) -> list[dict]:
    """Ingest sensor files one after another as one transaction (all files or none).

    ``kw`` goes to :func:`ingest_sensor_file`; ``on_file(result)``, if given, is called after
    each file (progress bars). A bad file stops the run and nothing of it is stored.
    """
    run = Archive(archive_url, "a").begin(f"ingest sensors {site_id}/{network_id}")
    fork = run.fork()
    out = []
    for p in paths:
        r = ingest_sensor_file(archive_url, site_id, network_id, str(p), fork=fork, **kw)
        out.append(r)
        if on_file is not None:
            on_file(r)
    run.merge([fork])
    run.commit()
    for r in out:
        r.pop("fork", None)
    return out


def record_results(plan: ImagePlan, results: list[dict], *, skip_bad: bool) -> dict:
    """Finish an image run: commit it, or drop it on a bad capture unless ``skip_bad``.

    Without ``skip_bad`` one bad capture drops the whole run, so the archive stays exactly as it
    was (no new slots, no images) and :class:`BadInputError` names the file. With ``skip_bad``
    the bad captures are quarantined, the slots they would have filled are removed (later images
    move into them before anything is committed) and the rest is committed in one commit.

    Returns
    -------
    dict
        Counts of captures ``written``, ``done`` (already stored) and ``bad``.
    """
    bad = [r for r in results if r["status"] == "bad"]
    if bad and not skip_bad:
        plan.run.abort()
        raise BadInputError(bad[0]["source"], bad[0]["reason"])
    seen: dict[int, ArchiveFork] = {}
    for r in results:
        f = r.get("fork")
        if f is not None:
            seen.setdefault(id(f.session), f)
    plan.run.merge(list(seen.values()))
    arc = plan.run.archive
    for r in bad:
        arc.quarantine(plan.site_id, r["source"], r["reason"], kind="image")
    if bad and plan.instrument_id in arc.instruments(plan.site_id):
        arc.drop_unfinished_slots(plan.site_id, plan.instrument_id, since=plan.first_new_slot)
    plan.run.commit()
    return {s: sum(r["status"] == s for r in results) for s in ("written", "done", "bad")}


# --- Prefect tasks (I/O tasks: retries only for transient store errors) -----------------------

__getattr__ = lazy_tasks(  # the Prefect tasks, made on first use (skycast.tasks.lazy_tasks)
    globals(),
    ingest_capture_task=(ingest_capture, {"name": "ingest-capture", "retries": 1,
                                          "retry_delay_seconds": 2,
                                          "retry_condition_fn": transient_io_error}),
    ingest_sensor_file_task=(ingest_sensor_file, {"name": "ingest-sensor-file", "retries": 1,
                                                  "retry_delay_seconds": 2,
                                                  "retry_condition_fn": transient_io_error}),
)
