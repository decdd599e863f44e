"""Tasks of the height stage: one pair at one time, a day of pairs, and the product write.

The plain functions take a pair file path, UTC times as ISO strings, a data root and an
archive URL (never arrays) and return JSON-safe records; ``skycast stereo`` calls
:func:`stereo_once` directly (no Prefect), the flow in ``skycast.flows.height`` runs the
Prefect tasks of :func:`prefect_tasks`.

A record (the ``skycast stereo --json`` object): ``pair``, ``time`` (the reference image's UTC
time), ``method``, ``height_p20_m``, ``height_p50_m``, ``height_p80_m`` [m above the reference
camera, the site's altitude], ``n_points``, ``seconds`` (the method's wall time), ``layers``,
``time_difference_s``, ``cameras``, ``images`` (sources), ``calibrations`` (ids) and
``provenance``.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd

from skycast import __version__
from skycast.config import config_hash
from skycast.errors import BadInputError
from skycast.jsonable import clean_json
from skycast.times import to_utc, to_utc_timestamp

__all__ = ["run_stereo", "stereo_once", "working_size_defaults", "pair_times", "pair_times_in", "stereo_day",
           "write_heights_records", "compare_with_ceilometer", "prefect_tasks", "clean_json"]


def _with_reduce(pair, reduce: int | None = None):
    if reduce is not None:  # e.g. a quick demo run on smaller images
        cams = tuple(c.model_copy(update={"images": c.images.model_copy(
            update={"reduce": int(reduce)})}) for c in pair.cameras)
        pair = pair.model_copy(update={"cameras": cams})
    return pair


def run_stereo(pair_path: str, time: str, *, data_dir: str | None = None,
               configs_dir: str | None = None, method: str | None = None,
               options: dict | None = None, archive: str | None = None,
               keep_rectified: bool = False, reduce: int | None = None,
               defaults: dict | None = None):
    """Read the pair's inputs at ``time`` and run the height method.

    Returns ``(record, result, (inputs1, inputs2))``; ``record`` is the JSON-safe contract
    object, ``result`` the :class:`skycast.height.pair.HeightResult`. ``reduce`` overrides the
    pair file's down-scaling of image files. Method options: ``defaults`` (e.g. the nightly
    run's working size), then the pair file's ``options.<method>``, then ``options``, each
    overriding the one before.
    """
    from skycast.height.interface import get_method
    from skycast.storage.stereo import load_camera_inputs, load_pair

    pair, site, cdir = load_pair(pair_path, configs_dir=configs_dir, archive=archive)
    pair = _with_reduce(pair, reduce)
    a = load_camera_inputs(pair, site, cdir, 0, time, data_dir=data_dir)
    b = load_camera_inputs(pair, site, cdir, 1, a.time, data_dir=data_dir)
    name = method or pair.method
    fn = get_method(name)
    opts = {**(defaults or {}), **pair.options.get(name, {}), **(options or {})}
    if name in ("dp", "sgbm"):
        opts.setdefault("keep_rectified", keep_rectified)
        opts.setdefault("keep_rgb", keep_rectified)
    try:
        res = fn(a.image, b.image, a.camera, b.camera, cloud1=a.cloud, cloud2=b.cloud,
                 height_range_m=tuple(pair.height_range_m), max_zenith_deg=pair.max_zenith_deg,
                 **opts)
    except TypeError as exc:
        raise BadInputError(str(pair_path), f"options {sorted(opts)} do not fit method "
                            f"{name!r}: {exc}") from None
    except BadInputError as exc:  # e.g. no common sky: the pair file is what to fix
        if exc.source.startswith("pair "):
            raise BadInputError(str(pair_path), exc.reason) from None
        raise
    summ = res.summary()
    rec = {
        "pair": pair.id, "time": a.time.isoformat().replace("+00:00", "Z"), **summ,
        "time_difference_s": abs((b.time - a.time).total_seconds()),
        "cameras": [a.camera.id, b.camera.id],
        "images": {a.camera.id: a.sources, b.camera.id: b.sources},
        "calibrations": {a.camera.id: a.calibration_id, b.camera.id: b.calibration_id},
    }
    seeded = sorted(set(a.truth_assisted) | set(b.truth_assisted))
    if seeded:  # an archived calibration seeded from the twin's truth (skycast.truth)
        rec["truth_assisted"] = seeded
    # provenance that two runs on copies of one archive share: the pair config without the
    # archive it was pointed at, image sources of that archive without its URL
    rec["provenance"] = {"pair_config_hash": _pair_hash(pair), "method": name,
                         "options": {k: v for k, v in opts.items()
                                     if k not in ("keep_rectified", "keep_rgb")},
                         "calibrations": rec["calibrations"],
                         "images": {k: [_in_archive(s, pair.archive) for s in v]
                                    for k, v in rec["images"].items()},
                         "code_version": __version__}
    return clean_json(rec), res, (a, b)


def _pair_hash(pair) -> str:
    """:func:`config_hash` of a pair config with its ``archive`` left out."""
    return config_hash(pair.model_copy(update={"archive": None}))


def _in_archive(source: str, archive: str | None) -> str:
    """An image source of the pair's own archive as ``archive:<path in it>``."""
    archive = None if archive is None else str(archive)  # a path object too
    if archive and source.startswith(f"{archive}:"):
        return "archive:" + source[len(archive) + 1:]
    return source


def stereo_once(pair_path: str, time: str, *, data_dir: str | None = None,
                configs_dir: str | None = None, method: str | None = None,
                archive: str | None = None, defaults: dict | None = None) -> dict:
    """The ``skycast stereo`` record of one pair at one time (``defaults``: method options
    under the pair file's, see :func:`run_stereo`)."""
    return run_stereo(pair_path, time, data_dir=data_dir, configs_dir=configs_dir,
                      method=method, archive=archive, defaults=defaults)[0]


def working_size_defaults(method: str, working_size_px: int | None) -> dict:
    """The method options of a stereo working size (the nightly ``height.working_size_px``,
    seed section 5.3.5): ``max_size_px`` for the dp method, whose error at the working size
    was measured (``bench/stereo_nightly.py``); nothing for the others (sgbm keeps its own
    size, gpm has no pseudo-images) or when None."""
    if working_size_px is None or method != "dp":
        return {}
    return {"max_size_px": int(working_size_px)}


def pair_times(pair_path: str, day: str, *, data_dir: str | None = None,
               configs_dir: str | None = None, archive: str | None = None) -> list[str]:
    """UTC times (ISO) in one UTC day at which both cameras have an image within the pair's
    time tolerance (the reference camera's times)."""
    return pair_times_in(pair_path, day, day, data_dir=data_dir, configs_dir=configs_dir,
                         archive=archive)


def pair_times_in(pair_path: str, start: str, end: str, *, data_dir: str | None = None,
                  configs_dir: str | None = None, archive: str | None = None) -> list[str]:
    """UTC times (ISO) in the UTC days ``start`` to ``end`` (inclusive) at which both cameras
    have an image within the pair's time tolerance (the reference camera's times)."""
    from skycast.storage.stereo import capture_times, instrument_config, load_pair

    pair, site, cdir = load_pair(pair_path, configs_dir=configs_dir, archive=archive)
    data = Path(data_dir) if data_dir else None
    tt = []
    for cam in pair.cameras:
        inst, _ = instrument_config(pair, cam, site, cdir)
        tt.append(capture_times(pair, cam, site, inst, data)[0])
    d0 = to_utc_timestamp(start, source="start", timezone="UTC").normalize()
    d1 = to_utc_timestamp(end, source="end", timezone="UTC").normalize() + pd.Timedelta(days=1)
    t1 = tt[0][(tt[0] >= d0) & (tt[0] < d1)]
    t2 = tt[1].sort_values()
    out = []
    for t in t1:
        if len(t2) and np.min(np.abs((t2 - t).total_seconds())) <= pair.time_tolerance_s:
            out.append(t.isoformat())
    return out


def stereo_day(pair_path: str, day: str, *, data_dir: str | None = None,
               configs_dir: str | None = None, method: str | None = None,
               archive: str | None = None, skip: list[str] | None = None) -> dict:
    """Heights of every simultaneous pair of one UTC day.

    Returns ``{"records": [...], "failed": [{"time", "reason"}], "skipped": n}``; times in
    ``skip`` (already stored) are not recomputed; a bad pair is reported, not fatal.
    """
    from skycast.errors import SkycastError

    done = {pd.Timestamp(s) for s in (skip or [])}
    recs, failed, skipped = [], [], 0
    for t in pair_times(pair_path, day, data_dir=data_dir, configs_dir=configs_dir,
                        archive=archive):
        if pd.Timestamp(t) in done:
            skipped += 1
            continue
        try:
            recs.append(stereo_once(pair_path, t, data_dir=data_dir, configs_dir=configs_dir,
                                    method=method, archive=archive))
        except SkycastError as exc:
            failed.append({"time": t, "reason": str(exc)})
    return {"records": recs, "failed": failed, "skipped": skipped}


def write_heights_records(archive: str, pair_path: str, records: list[dict], *,
                          configs_dir: str | None = None, method: str | None = None,
                          images_archive: str | None = None) -> dict:
    """Merge records into the archive's ``height/<pair>`` product of the pair's site.

    Heights of a truth-assisted pair (:func:`skycast.height.pair_config.pair_truth_assisted`),
    and records mapped through an archived calibration seeded from the twin's truth (their
    ``truth_assisted``, or a calibration id whose entry says so), go to ``height/<pair>_truth``
    (:func:`skycast.truth.truth_product_name`) with ``truth_assisted`` on it and in the answer.
    With records of both kinds, the answer is the truth-assisted product's with the blind
    one's under ``blind``."""
    from skycast.height.pair_config import pair_truth_assisted
    from skycast.storage.archive import Archive
    from skycast.storage.stereo import load_pair

    pair, site, _ = load_pair(pair_path, configs_dir=configs_dir, archive=images_archive)
    base = pair_truth_assisted(pair)  # a truth camera or mask: height/<pair>_truth
    seeded = _seeded_calibrations(pair, site.id)
    groups: dict[tuple[str, ...], list[dict]] = {}
    for r in records:
        key = tuple(sorted(set(base) | set(_record_assisted(r, seeded))))
        groups.setdefault(key, []).append(r)
    arc = Archive(archive, "a")
    if site.id not in arc.sites():
        arc.ensure_site(site)
    if not groups:
        groups[tuple(base)] = []
    out = {key: _write_group(arc, site.id, pair, list(key), recs, method)
           for key, recs in sorted(groups.items(), key=lambda kv: len(kv[0]))}
    if len(out) == 1:
        return next(iter(out.values()))
    blind = out.pop((), None)
    res = next(iter(out.values()))
    return {**res, **({"blind": blind} if blind is not None else {})}


def _write_group(arc, site_id: str, pair, assisted: list[str], records: list[dict],
                 method: str | None) -> dict:
    from skycast.storage.heights import product_name, write_heights
    from skycast.truth import truth_attrs, truth_product_name

    pid = truth_product_name(pair.id, assisted)
    mark = {"truth_assisted": assisted} if assisted else {}
    if not records:
        return {"written": 0, "product": product_name(pid), "site": site_id, **mark}
    ds = write_heights(arc, site_id, pid, records, method=method or pair.method,
                       provenance={"pair": pair.id, "pair_config_hash": _pair_hash(pair),
                                   "code_version": __version__, **mark})
    if assisted:
        arc.update_attrs(f"{site_id}/products/{product_name(pid)}", truth_attrs(assisted))
    return {"written": len(records), "rows": int(ds.sizes["time"]),
            "product": product_name(pid), "site": site_id, **mark}


def _seeded_calibrations(pair, site_id: str) -> set[tuple[str, str]]:
    """``(camera, calibration id)`` of the pair's archived calibrations stored as seeded from
    the twin's truth (their entry's ``truth_assisted``)."""
    from skycast.storage.archive import Archive
    from skycast.storage.calibrations import list_calibrations

    out: set[tuple[str, str]] = set()
    for cam in pair.cameras:
        spec = cam.calibration
        url = spec.archive or pair.archive
        if spec.source != "archive" or not url:
            continue
        out |= {(cam.id, str(e.get("id"))) for e in list_calibrations(
            Archive(url, "r"), spec.site or site_id, spec.instrument or cam.id)
            if e.get("truth_assisted")}
    return out


def _record_assisted(rec: dict, seeded: set[tuple[str, str]]) -> list[str]:
    """What of a height record came from the twin's truth: its ``truth_assisted``, or
    ``calibration`` when a calibration it used is in ``seeded``."""
    out = set(rec.get("truth_assisted") or ())
    if any((cam, str(cid)) in seeded for cam, cid in (rec.get("calibrations") or {}).items()):
        out.add("calibration")
    return sorted(out)


def compare_with_ceilometer(archive: str, site: str, pair_id: str, *,
                            ceilometer_file: str | None = None, network: str | None = None,
                            station: str | None = None, window_s: float = 600.0,
                            height_offset_m: float = 0.0) -> dict:
    """Table 5.1 for the archive's ``height/<pair_id>`` product against a ceilometer.

    The ceilometer comes from ``ceilometer_file`` (ARM netCDF or CL31 messages), else from the
    sensor table ``network`` of the site (:func:`skycast.storage.ceilometer.store_ceilometer`),
    else from the twin's ``truth_ceilometer`` product. ``height_offset_m``: the ceilometer's
    height above the reference camera. Returns ``{"rows": [...], "summary": {...}}``.
    """
    from skycast.height.ceilometer import comparison_table, table_summary
    from skycast.storage.archive import Archive
    from skycast.storage.ceilometer import archive_ceilometer, read_ceilometer, twin_ceilometer
    from skycast.storage.heights import product_name, read_heights

    arc = Archive(archive, "r")
    ds = read_heights(arc, site, pair_id)
    if ds is None:
        raise BadInputError(f"{archive}:{site}/products/{product_name(pair_id)}",
                            "no height product (run skycast stereo-days first)")
    if ceilometer_file:
        ceil = read_ceilometer(ceilometer_file)
    elif network:
        ceil = archive_ceilometer(arc, site, network, station)
    else:
        ceil = twin_ceilometer(arc, site, station=station)
    imager = pd.DataFrame({k: ds[k].values for k in ("height_p20_m", "height_p50_m",
                                                     "height_p80_m")},
                          index=to_utc(ds["time"].values, source=pair_id, timezone="UTC"))
    tab = comparison_table(imager, ceil, window_s=window_s, height_offset_m=height_offset_m)
    rows = [{"time": t.isoformat(), **{k: v for k, v in r.items()}}
            for t, r in tab.iterrows()]
    return clean_json({"rows": rows, "summary": table_summary(tab),
                       "ceilometer": ceil.attrs.get("source")})


@functools.cache
def prefect_tasks():
    """``(stereo_day_task, write_heights_task)``: the Prefect tasks, built on first use so that
    ``skycast stereo`` (one pair, no flow) does not import Prefect."""
    from prefect import task

    return (task(stereo_day, name="height-stereo-day", retries=1),
            task(write_heights_records, name="height-write-product", retries=1))
