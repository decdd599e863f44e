"""Motion tasks over an archive: per-pair estimates in blocks, then the filtered product.

The plain functions take an archive URI, ids, ISO times and method names (no arrays cross a
task boundary) and are what the Prefect tasks below wrap.

- :func:`plan_motion`: the image times of a window, cut into blocks that overlap by one image;
- :func:`estimate_block`: for each consecutive pair of a block, cloud maps at the layer height
  (eq. 6.1, :class:`skycast.motion.cloudmap.CloudMapProjector`) of the red-blue ratio, the
  cloud mask of the detection stage's default method (its cloud fraction feeds the level-2
  screening), the pair's motion by the chosen method and the raw NCC vectors (for the layers);
- :func:`attach_layers`: the layers of each pair of consecutive records, where the pairs before
  it are at hand (a worker's part), so that :func:`finish_motion` has only the rest to split;
- :func:`finish_motion`: level-2 screening and the eq. 4.2 filter over the whole window in time
  order, two-layer resolution on the NCC vectors pooled over five pairs, and the product
  ``/<site>/products/motion/<instrument>`` (dims ``time`` and ``layer``).

Product variables: ``u``, ``v`` (filtered, m s-1, east / north, at ``cloud_base_height``),
``u_raw``, ``v_raw`` (the method's per-pair vector), ``flags`` (``skycast.motion.qc.FLAGS``),
``n_vectors``, ``n_raw``, ``cloud_fraction``, ``dt`` [s]; ``layer_u``, ``layer_v``,
``layer_n_vectors`` (time, layer): the apparent velocities of up to two layers on the map
(``skycast.motion.layers.rescale`` converts with a layer's own height).
"""

from __future__ import annotations

import json
from functools import lru_cache

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.products import concat_rows
from skycast.tasks.lazy_tasks import lazy_tasks
from skycast.tasks.threads import single_threaded_in_dask_worker
from skycast.times import to_datetime64, to_naive_utc_timestamp, to_utc

__all__ = ["plan_motion", "estimate_block", "attach_layers", "finish_motion", "camera_model_for", "block_heights",
           "heights_source", "layer_height_for", "product_name"]

MAX_ZENITH_DEG = 75.0


def product_name(instrument: str, camera: str = "auto") -> str:
    """``motion/<instrument>``; ``motion/<instrument>_truth`` when mapped with the twin's true
    camera (:func:`skycast.truth.truth_product_name`)."""
    from skycast.truth import truth_assisted, truth_product_name

    return truth_product_name(f"motion/{instrument}", truth_assisted(camera=camera))


def camera_model_for(arc: Archive, site: str, instrument: str, camera: str):
    """The camera model to map with (:func:`skycast.storage.cameras.camera_for`: ``auto`` =
    the stored calibration, else the instrument config's nominal camera; ``calibration``,
    ``nominal``; ``truth`` only when named)."""
    from skycast.storage.cameras import camera_for

    return camera_for(arc, site, instrument, camera).model


def _ceilometer_series(arc: Archive, site: str):
    """The first sensor network's ceilometer cloud bases as a
    :class:`skycast.height.ladder.HeightSeries` (every record; the ladder reads only the past),
    or None."""
    from skycast.height.ladder import height_series

    for net in arc.networks(site):
        ds = arc.sensors(site, net)
        if "cloud_base_height" not in ds:
            continue
        da = ds["cloud_base_height"].load()
        t = pd.DatetimeIndex(da["time"].values).asi8
        return height_series(t, da.values.reshape(t.size, -1),
                             f"ceilometer cloud base of sensors/{net}")
    return None


def block_heights(arc: Archive, site: str, blocks: list[list[str]],
                  height_m: float | None) -> list[tuple[float, str]]:
    """The cloud-map height of each block of :func:`plan_motion` and its source, from data at
    or before the block's first image (:func:`skycast.height.ladder.map_height_at`)."""
    from skycast.height.ladder import map_height_at

    if height_m is not None:
        if not height_m > 0:
            raise BadInputError("--height-m", f"must be > 0, got {height_m}")
        return [(float(height_m), "configured")] * len(blocks)
    ceil = _ceilometer_series(arc, site)
    if ceil is None:
        raise BadInputError(arc.url, f"no cloud height for {site}: pass --height-m (no "
                            "ceilometer cloud_base_height in the sensors)")
    out = []
    for b in blocks:
        t0 = to_utc(b[0], source="block start", timezone="UTC")[0].value
        out.append(map_height_at(t0, ceilometer=ceil))
    return out


def heights_source(heights: list[tuple[float, str]]) -> str:
    """One line naming the sources of :func:`block_heights` (how many blocks each)."""
    from collections import Counter

    c = Counter(src for _, src in heights)
    if len(c) == 1:
        return next(iter(c))
    return "per block, from data before each: " + "; ".join(f"{s} ({n} blocks)"
                                                            for s, n in c.most_common())


def layer_height_for(arc: Archive, site: str, start: str | None, end: str | None,
                     height_m: float | None) -> tuple[float, str]:
    """The cloud-map height at the window's start (data at or before ``start`` only; the
    first ceilometer record's time when no start is given) and its source; see
    :func:`block_heights` for the per-block heights the motion stage uses."""
    if height_m is None and start is None:
        ceil = _ceilometer_series(arc, site)
        if ceil is None or not ceil.time_ns.size:
            raise BadInputError(arc.url, f"no cloud height for {site}: pass --height-m (no "
                                "ceilometer cloud_base_height in the sensors)")
        start = pd.Timestamp(int(ceil.time_ns[0]), tz="UTC").isoformat()
    return block_heights(arc, site, [[start or "1970-01-01T00:00:00Z"]], height_m)[0]


def plan_motion(archive: str, site: str, instrument: str, start: str | None = None,
                end: str | None = None, *, block_size: int = 30) -> list[list[str]]:
    """Blocks of ISO image times (each block repeats the previous block's last time)."""
    arc = Archive(archive, "r")
    ds = arc.images(site, instrument)
    t = pd.DatetimeIndex(ds["time"].values)  # naive, meaning UTC
    sel = np.ones(t.size, bool)
    if start:
        sel &= t >= to_naive_utc_timestamp(start, source="start", timezone="UTC")
    if end:
        sel &= t <= to_naive_utc_timestamp(end, source="end", timezone="UTC")
    iso = [x.isoformat() for x in t[sel]]
    if len(iso) < 2:
        raise BadInputError(f"{archive}:{site}/{instrument}", f"{len(iso)} image(s) in the "
                            "window; motion needs at least two")
    return [iso[i: i + block_size + 1] for i in range(0, len(iso) - 1, block_size)]


def _model_key(arc: Archive, site: str, instrument: str, camera: str) -> str:
    """The camera model of ``camera`` as a cache key (its JSON): a calibration stored later
    (the next day's refit in a reprocessing) gets its own cached view, never a stale one."""
    model = camera_model_for(arc, site, instrument, camera)
    return json.dumps(model.to_dict(), sort_keys=True, default=str)


@lru_cache(maxsize=4)
def _camera_view(archive: str, site: str, instrument: str, model_key: str):
    """The camera model of ``model_key`` (:func:`_model_key`) and what of it does not depend
    on the map height: each pixel's view direction, the sky within ``MAX_ZENITH_DEG``, the
    instrument kind and position, and the shadowband geometry of a TSI (the per-pixel view
    directions of a 1000 px image are the costly part; one set serves every block and
    height)."""
    from skycast.camera.model import CameraModel

    arc = Archive(archive, "r")
    model = CameraModel.from_dict(json.loads(model_key))
    inst = arc.instrument_config(site, instrument)
    pos = tuple(inst.position_enu_m) if inst is not None else (0.0, 0.0, 0.0)
    w, h = model.image_size
    zen, az = model.view_directions(h, w)
    with np.errstate(invalid="ignore"):
        sky = np.isfinite(zen) & (zen <= MAX_ZENITH_DEG)
    kind = inst.kind if inst is not None else "usi"
    band = None
    if kind == "tsi":  # the shadowband turns with the sun: a moving dark strip, not cloud
        cfg = arc.site_config(site)
        if cfg is not None:
            band = (zen, az, cfg.latitude, cfg.longitude, cfg.altitude_m)
    return model, pos, sky, kind, band


@lru_cache(maxsize=8)
def _projector_for(archive: str, site: str, instrument: str, model_key: str, height_m: float,
                   map_px: int):
    from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector

    model, pos, sky, kind, band = _camera_view(archive, site, instrument, model_key)
    grid = CloudMapGrid.covering(height_m, max_zenith_deg=MAX_ZENITH_DEG, n=map_px,
                                 center_enu_m=pos[:2])
    proj = CloudMapProjector(model, height_m, grid, camera_enu_m=pos,
                             max_zenith_deg=MAX_ZENITH_DEG)
    _ = proj.pixel_coords
    return proj, sky, kind, band


_MODEL_KEYS: dict[tuple, str] = {}
""":func:`_model_key` per (archive, snapshot, site, instrument, camera): a committed snapshot
never changes, so its camera is looked up once (a look-up reads the calibrations, about 70 ms,
and every block of images asked for it)."""


def _snapshot_model_key(arc: Archive, site: str, instrument: str, camera: str) -> str:
    """:func:`_model_key` of what ``arc`` reads, looked up once per committed snapshot."""
    snap = arc.snapshot_id
    if snap is None:  # inside a transaction: what it wrote so far
        return _model_key(arc, site, instrument, camera)
    k = (arc.url, snap, site, instrument, camera)
    if k not in _MODEL_KEYS:
        if len(_MODEL_KEYS) > 64:
            _MODEL_KEYS.clear()
        _MODEL_KEYS[k] = _model_key(arc, site, instrument, camera)
    return _MODEL_KEYS[k]


def _projector(archive: str, site: str, instrument: str, camera: str, height_m: float,
               map_px: int, *, arc: Archive | None = None):
    """``(projector, sky, kind, band)`` of ``camera``'s current model at ``height_m``
    (cached per model and height; the view directions per model; the model per committed
    snapshot of the archive). ``arc``: the archive as already opened (read only)."""
    arc = Archive(archive, "r") if arc is None else arc
    key = _snapshot_model_key(arc, site, instrument, camera)
    return _projector_for(archive, site, instrument, key, float(height_m), int(map_px))


def _finished_slots(arc: Archive, site: str, instrument: str, times) -> list[int]:
    """The image slot of each of ``times`` (one look-up of the cube's times and ledger for
    all of them); KeyError naming the first time without a finished image."""
    t_ns = np.asarray(arc.image_times(site, instrument), "datetime64[ns]").astype(np.int64)
    slot_of = {int(v): i for i, v in enumerate(t_ns)}
    out = [slot_of.get(pd.Timestamp(t).value, -1) for t in times]
    # the ledger entries of these slots only (a day's ledger is one stored element per slot)
    done = arc.image_ledger(site, instrument).done_at(out) if out else np.zeros(0, bool)
    for t, i, ok in zip(times, out, done, strict=True):
        if i < 0 or not ok:
            raise KeyError(f"{arc.url}: no finished image at {pd.Timestamp(t).isoformat()}Z "
                           f"of {site}/{instrument}")
    return out


def _frame(arc: Archive, site: str, instrument: str, t, proj, sky, kind: str, band=None,
           slot: int | None = None, reader=None):
    """Ratio map and cloud fraction of one image: the per-image step
    (:func:`skycast.detect.frame.detect_frame`, the default method) on the camera's sky, with
    the TSI's shadowband left out (it turns with the sun: a moving dark strip, not cloud).
    ``slot``: the image's slot when already looked up (:func:`_finished_slots`); ``reader``:
    the block's :meth:`~skycast.storage.image_cube.ImageCubeMixin.slot_reader` holding it."""
    if slot is None:
        slot = _finished_slots(arc, site, instrument, [t])[0]
    if reader is not None:
        return _frame_of(reader.radiance(slot)[..., :3], reader.encoding(slot), t, proj, sky,
                         band)
    rgb = arc.radiance_slot(site, instrument, slot)[..., :3]
    return _frame_of(rgb, arc.image_encoding(site, instrument, slot=slot), t, proj, sky, band)


def _frame_of(rgb, encoding: str, t, proj, sky, band=None):
    """:func:`_frame` on an image already read (``encoding``: the archive's, display or
    linear)."""
    from skycast.detect.frame import detect_frame

    geometry = None
    if band is not None:
        from skycast.camera.solar import sun_position
        from skycast.detect.interface import SolarGeometry

        zen, az, lat, lon, alt = band
        zs, azs = sun_position(to_utc(t, source="image time", timezone="UTC"), lat,
                               lon, alt)
        geometry = SolarGeometry(zen, az, float(zs[0]), float(azs[0]))
    # the ratio field alone goes onto the map (detect_frame's projector would remap the
    # classes too, which motion does not use): the same ratio map, one remap less
    fr = detect_frame(rgb, encoding=encoding, sky=sky, geometry=geometry,
                      shadowband=geometry is not None, ratio=True)
    return proj.to_map(fr.ratio), fr.total_cloud_fraction


def _default_of(fn, name: str):
    """The default of keyword ``name`` of ``fn`` (None when it has none)."""
    import inspect

    p = inspect.signature(fn).parameters.get(name)
    return None if p is None or p.default is inspect.Parameter.empty else p.default


def estimate_block(archive: str, site: str, instrument: str, times: list[str], *,
                   method: str, height_m: float, camera: str = "auto",
                   map_px: int = 256) -> list[dict]:
    """Per-pair motion records of consecutive ``times`` (module docstring)."""
    from skycast.motion.cloudmap import smooth_map
    from skycast.motion.interface import get_method
    from skycast.motion.layers import LAYER_VECTOR_STEP_PX
    from skycast.motion.ncc import ncc_vectors

    single_threaded_in_dask_worker()
    arc = Archive(archive, "r")
    proj, sky, kind, band = _projector(archive, site, instrument, camera, float(height_m),
                                       map_px, arc=arc)
    fn = get_method(method)
    prepare = getattr(fn, "prepare", None)  # a dense method's per-map step
    # a dense method's prepare smooths by one cell first, as the NCC vectors' maps are: the
    # smoothed map is made once and handed to it (prepare(smoothed, smooth_cells=0) is
    # prepare(map) with its default smooth_cells=1)
    shared = prepare is not None and _default_of(prepare, "smooth_cells") == 1.0
    dx = proj.grid.spacing_m
    out = []
    prev = None
    slots = _finished_slots(arc, site, instrument, times)
    reader = arc.slot_reader(site, instrument, slots)  # scale factors, encodings: one read
    for iso, slot in zip(times, slots, strict=True):
        # each image is read and mapped once: it is the later map of one pair and the earlier
        # of the next (and so is its smoothed map, for the NCC vectors)
        t = pd.Timestamp(iso)
        cur = [t, *_frame(arc, site, instrument, t, proj, sky, kind, band, slot=slot,
                          reader=reader), None]
        if shared:
            cur[3] = smooth_map(cur[1], 1.0)
            cur.append(prepare(cur[3], smooth_cells=0.0))
        else:
            cur.append(prepare(cur[1]) if prepare is not None else None)
        if prev is not None:
            dt = (cur[0] - prev[0]).total_seconds()
            est = fn(prev[1], cur[1], dt, spacing_m=dx, **(
                {"prepared": (prev[4], cur[4])} if prepare is not None else {}))
            if est.vectors is None:
                prev[3] = smooth_map(prev[1], 1.0) if prev[3] is None else prev[3]
                cur[3] = smooth_map(cur[1], 1.0) if cur[3] is None else cur[3]
            vec = est.vectors if est.vectors is not None else ncc_vectors(
                prev[3], cur[3], dt, spacing_m=dx, step_px=LAYER_VECTOR_STEP_PX)
            out.append({"time": cur[0].isoformat(), "dt_s": dt, "u_raw": est.u_ms,
                        "v_raw": est.v_ms, "n_vectors": est.n_vectors,
                        "n_raw": len(vec) if est.vectors is not None else est.n_vectors,
                        "flags": est.flags, "cloud_fraction": cur[2],
                        "vec_u": vec.u_ms.tolist(), "vec_v": vec.v_ms.tolist(),
                        "vec_corr": vec.corr.tolist(), "vec_flags": vec.flags.tolist(),
                        "vec_row": vec.row.tolist(), "vec_col": vec.col.tolist(),
                        "spacing_m": dx, "map_height_m": float(height_m)})
        prev = cur
    return out


def _merge_stored(arc: Archive, site: str, name: str, ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with the stored product's rows outside ``ds``'s time span (other days of a
    reprocessing, earlier windows), in time order: a window's run replaces its own span only.
    Rows stored before ``map_height_m`` existed get the stored product's map height."""
    try:
        old = arc.product(site, name).load()
    except KeyError:
        return ds
    t = old["time"].values
    keep = (t < ds["time"].values[0]) | (t > ds["time"].values[-1])
    if not keep.any():
        return ds
    old = old.isel(time=np.flatnonzero(keep))
    if "map_height_m" not in old:
        old["map_height_m"] = ("time", np.full(old.sizes["time"],
                                               float(old.attrs["cloud_base_height_m"])),
                               ds["map_height_m"].attrs)
    old = old[list(ds.data_vars)]
    return concat_rows(old, ds, "time", join="outer", data_vars="all")


LAYER_PAIRS = 5
"""The layers at a pair are split from the NCC vectors of that pair and the four before it."""


def _layers_of(window: list[dict]) -> list[list[float]]:
    """``[[u, v, n], [u, v, n]]`` of up to two layers (:func:`skycast.motion.layers.
    resolve_layers`) from the pooled NCC vectors of ``window`` (consecutive records, the pair
    last); NaN for a layer not found."""
    from skycast.motion.layers import resolve_layers
    from skycast.motion.ncc import TileVectors

    for r in window:
        if "vec_u" not in r:
            raise ValueError(f"motion record at {r['time']} has no vectors left: its layers "
                             "must be attached where its vectors were")
    cat = {k: np.concatenate([np.asarray(r[k], float) for r in window]) for k in _VEC_KEYS}
    # each vector's displacement over its own pair's step [cells]; the pooled set carries the
    # pair's (last record's) step and spacing
    scale = np.concatenate([np.full(len(r["vec_u"]), r["dt_s"] / r["spacing_m"])
                            for r in window])
    pair = window[-1]
    vec = TileVectors(cat["vec_row"], cat["vec_col"], cat["vec_v"] * scale,
                      cat["vec_u"] * scale, cat["vec_u"], cat["vec_v"], cat["vec_corr"],
                      cat["vec_flags"].astype(np.uint8), int(cat["vec_u"].size),
                      float(pair["dt_s"]), float(pair["spacing_m"]))
    out = [[np.nan] * 3, [np.nan] * 3]
    for k, L in enumerate(resolve_layers(vec)[:2]):
        out[k] = [float(L.u_ms), float(L.v_ms), float(L.n_vectors)]
    return out


_VEC_KEYS = ("vec_u", "vec_v", "vec_corr", "vec_flags", "vec_row", "vec_col")


def attach_layers(records: list[dict], *, first: bool) -> list[dict]:
    """``records`` (consecutive pairs of :func:`estimate_block`, in time order, e.g. the blocks
    of one worker's part) with each pair's layers (``"layers"``, as :func:`finish_motion`
    computes them) wherever the pairs before it are in ``records`` too: every pair when
    ``first`` (nothing comes before them), else all but the first ``LAYER_PAIRS - 1``.
    The raw vectors are then dropped from every record but the first and last
    ``LAYER_PAIRS - 1`` (the ones :func:`finish_motion` still needs, for the pairs left
    without layers here and the next part's first pairs), so that less crosses between
    processes; the product does not change."""
    m = LAYER_PAIRS - 1
    out = []
    for i, r in enumerate(records):
        if first or i >= m:
            r = {**r, "layers": _layers_of(records[max(0, i - m): i + 1])}
        out.append(r)
    for i in range(m, len(out) - m):
        out[i] = {k: v for k, v in out[i].items() if k not in _VEC_KEYS}
    return out


def finish_motion(archive: str, site: str, instrument: str, records: list[dict], *,
                  method: str, height_m: float, height_source: str,
                  camera: str = "auto") -> dict:
    """Filter (eq. 4.2), resolve layers, write ``motion/<instrument>``; return a summary.

    ``height_m`` is the map height of records that carry none of their own
    (``map_height_m``, :func:`estimate_block`). The layers at a pair come from that pair and
    the four before it (nothing later). The records' time span replaces the same span of a
    stored product; its other rows stay."""
    from skycast.motion.filter import filter_series
    from skycast.motion.qc import FLAGS
    from skycast.storage.cameras import camera_for
    from skycast.truth import truth_assisted, truth_attrs, truth_product_name

    cam = camera_for(Archive(archive, "r"), site, instrument, camera)
    assisted = sorted(set(truth_assisted(camera=camera)) | set(cam.truth_assisted))
    name = truth_product_name(f"motion/{instrument}", assisted)
    recs = sorted({r["time"]: r for r in records}.values(), key=lambda r: r["time"])
    if not recs:
        raise BadInputError(f"{archive}:{site}/{instrument}", "no image pair to estimate from")
    t = pd.DatetimeIndex([pd.Timestamp(r["time"]) for r in recs])
    ts = (t - t[0]).total_seconds().to_numpy()
    g = {k: np.array([r[k] for r in recs], float) for k in
         ("u_raw", "v_raw", "n_vectors", "n_raw", "flags", "cloud_fraction", "dt_s")}
    uf, vf, fl = filter_series(ts, g["u_raw"], g["v_raw"], n_raw=g["n_raw"].astype(int),
                               cloud_fraction=np.nan_to_num(g["cloud_fraction"]))
    fl = fl | g["flags"].astype(int)
    lay = np.full((len(recs), 2, 3), np.nan)
    for i, r in enumerate(recs):
        lay[i] = r["layers"] if "layers" in r else _layers_of(recs[max(0, i - LAYER_PAIRS + 1):
                                                                    i + 1])
    hmap = np.array([float(r.get("map_height_m", height_m)) for r in recs])
    ms = {"units": "m s-1"}
    ds = xr.Dataset(
        {
            "u": ("time", uf, {**ms, "long_name": "filtered cloud motion toward east (eq. 4.2)"}),
            "v": ("time", vf, {**ms, "long_name": "filtered cloud motion toward north (eq. 4.2)"}),
            "u_raw": ("time", g["u_raw"], {**ms, "long_name": f"{method} motion toward east"}),
            "v_raw": ("time", g["v_raw"], {**ms, "long_name": f"{method} motion toward north"}),
            "flags": ("time", fl.astype("int64"), {"units": "1", "long_name": "quality flags",
                                                   "flag_masks": [1, 2, 4, 8, 16, 32]}),
            "n_vectors": ("time", g["n_vectors"].astype("int64"),
                          {"units": "1", "long_name": "vectors (or textured cells) used"}),
            "n_raw": ("time", g["n_raw"].astype("int64"),
                      {"units": "1", "long_name": "raw vectors of the pair"}),
            "cloud_fraction": ("time", g["cloud_fraction"],
                               {"units": "1", "long_name": "cloud fraction of the image"}),
            "dt": ("time", g["dt_s"], {"units": "s", "long_name": "time since the previous "
                                                                  "image"}),
            "layer_u": (("time", "layer"), lay[..., 0], {**ms, "long_name": "apparent layer "
                                                         "motion toward east on the map"}),
            "layer_v": (("time", "layer"), lay[..., 1], {**ms, "long_name": "apparent layer "
                                                         "motion toward north on the map"}),
            "layer_n_vectors": (("time", "layer"), np.nan_to_num(lay[..., 2]).astype("int64"),
                                {"units": "1", "long_name": "NCC vectors of the layer"}),
            "map_height_m": ("time", hmap,
                             {"units": "m", "long_name": "height of the cloud map the motion "
                              "was measured on (speeds scale with it)"}),
        },
        coords={"time": ("time", to_datetime64(t, source="motion records", timezone="UTC"),
                         {"timezone": "UTC"}),
                "layer": ("layer", np.array(["layer1", "layer2"], dtype=object))},
        attrs={"method": method, "cloud_base_height_m": float(np.median(hmap)),
               "height_source": height_source, "camera": camera,
               "camera_source": cam.source, "calibration_id": cam.calibration_id,
               "instrument": instrument, **truth_attrs(assisted),
               "map_spacing_m": float(recs[0]["spacing_m"]),
               "flag_meanings": json.dumps({str(k): v for k, v in FLAGS.items()})},
    )
    arc = Archive(archive, "a")
    ds = _merge_stored(arc, site, name, ds)
    ds["time"].encoding = {"units": "nanoseconds since 1970-01-01", "dtype": "int64"}
    arc.write_product(site, name, ds, provenance={
        "method": method, "height_m": height_m, "camera": camera, "camera_source": cam.source,
        **({"truth_assisted": assisted} if assisted else {})})
    ok = fl == 0
    return {"product": name, "pairs": len(recs), "accepted": int(ok.sum()),
            "camera_source": cam.source, **({"truth_assisted": assisted} if assisted else {}),
            "median_u": float(np.nanmedian(uf)) if np.isfinite(uf).any() else None,
            "median_v": float(np.nanmedian(vf)) if np.isfinite(vf).any() else None,
            "height_m": float(np.median(hmap)), "height_source": height_source,
            "map_height_m_range": [float(hmap.min()), float(hmap.max())], "method": method}


__getattr__ = lazy_tasks(  # the Prefect tasks, made on first use (skycast.tasks.lazy_tasks)
    globals(),
    estimate_block_task=(estimate_block, {"name": "motion-estimate-block", "retries": 1}),
    finish_motion_task=(finish_motion, {"name": "motion-finish"}),
)
