"""Twin generation tasks: plan an archive, render blocks of images, write sensor records.

The plain functions take an archive URL, a scene file path and ISO times (never arrays) and are
what the Prefect tasks below wrap; ``skycast twin generate --engine local`` calls them directly.

Archive layout written (same as for real data, ``docs/TWIN.md``):

- ``/<site>/images/<camera>``: USI-like cameras as HDR composites of the rendered raw bracket,
  merged by the same chain as real raw brackets (``skycast.imaging.pipeline.process_raw_bracket``
  with the camera's dark and flat, then ``encode.to_uint16`` and a ``tonemap.preview``);
  TSI-like cameras as the 8-bit JPEG image, codes 0-255 (``scale_factor`` 1);
- ``/<site>/sensors/twin``: station GHI, plant power, ceilometer cloud base (time, station);
- products ``truth_cloud_class/<camera>`` (time, y, x) uint8, ``truth_cloud_base/<camera>``
  (time, y, x) float32 and ``truth_sun_px/<camera>`` (time) x, y; ``truth_layers`` (time, layer); ``truth_ceilometer`` (time);
  ``truth_camera/<camera>`` (the true camera model as JSON); ``truth_dark/<camera>`` and
  ``truth_flat/<camera>`` (the fixed pattern, what a dark and flat calibration would measure).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
from prefect import task

from skycast.config import config_hash
from skycast.errors import ConfigError, SkycastError
from skycast.storage.archive import Archive
from skycast.storage.configs import read_text
from skycast.storage.transactions import ArchiveFork
from skycast.tasks.retries import transient_io_error
from skycast.times import to_datetime64, to_ns, to_utc_timestamp
from skycast.twin.generate import render_frame, sensor_records
from skycast.twin.render import camera_model, fixed_pattern, prepare_camera
from skycast.twin.scene import TwinScene, instrument_config, parse_scene
from skycast.twin.truth import layer_tables
from skycast.twin.world import TwinWorld, daylight_times

__all__ = [
    "load_scene",
    "scene_times",
    "plan_twin",
    "render_block",
    "write_twin_sensors",
    "render_block_task",
    "write_twin_sensors_task",
    "SENSOR_NETWORK",
    "scene_path_checked",
    "run_twin_generate_local",
]

SENSOR_NETWORK = "twin"
PREVIEW_LONGEST = 512


def load_scene(scene_path: str) -> TwinScene:
    """Read and validate a scene YAML file (local path or fsspec URL)."""
    return parse_scene(read_text(scene_path), source=str(scene_path))


@functools.lru_cache(maxsize=4)
def _world(scene_path: str, scene_hash: str) -> TwinWorld:
    return TwinWorld(load_scene(scene_path))


@functools.lru_cache(maxsize=16)
def _camera(scene_path: str, scene_hash: str, camera_id: str):
    """The camera's per-pixel view (what rendering needs) and fixed pattern."""
    view = prepare_camera(_world(scene_path, scene_hash).scene.camera(camera_id))
    return view, _fixed(scene_path, scene_hash, camera_id)


@functools.lru_cache(maxsize=16)
def _fixed(scene_path: str, scene_hash: str, camera_id: str):
    """The camera's fixed pattern (dark, flat) or None for a TSI."""
    scene = _world(scene_path, scene_hash).scene
    cam = scene.camera(camera_id)
    return fixed_pattern(cam, seed=scene.seed) if cam.kind == "usi" else None


def scene_times(scene: TwinScene, start: str, days: int) -> pd.DatetimeIndex:
    """All image/sensor times of ``days`` UTC days from ``start`` (scene window, daylight)."""
    if days < 1:
        raise ConfigError(f"days: must be at least 1, got {days}")
    d0 = to_utc_timestamp(start, source="start (a UTC day)", timezone="UTC")
    parts = [daylight_times(scene, d0 + pd.Timedelta(days=i)) for i in range(days)]
    idx = parts[0].append(parts[1:]) if len(parts) > 1 else parts[0]
    return pd.DatetimeIndex(idx).unique().sort_values()


@functools.lru_cache(maxsize=8)
def _scene_times(scene_path: str, scene_hash: str, start: str, days: int) -> pd.DatetimeIndex:
    """:func:`scene_times` of a scene file, computed once per process (the plan and the
    sensor records of one run need the same times; each call is a day of sun positions)."""
    return scene_times(load_scene(scene_path), start, days)


def _single_threaded_in_workers() -> None:
    """Inside a Dask worker (one per core), keep OpenCV and numba to one thread each."""
    from skycast.tasks.threads import single_threaded_in_dask_worker

    single_threaded_in_dask_worker()


def _preview_shape(h: int, w: int) -> tuple[int, int]:
    s = PREVIEW_LONGEST / max(h, w)
    return max(1, round(h * s)), max(1, round(w * s))


def plan_twin(archive_url: str, scene_path: str, start: str, days: int, *,
              block_size: int = 20) -> dict:
    """Open the run: site, image-cube slots, truth templates and static truth, uncommitted.

    Returns
    -------
    dict
        ``scene_hash``, ``n_times``, ``blocks`` (list of ``{"times": [iso]}``, all cameras),
        ``days`` (list of ISO dates) and ``run`` (the :class:`~skycast.storage.archive.ArchiveRun`
        that :func:`render_block` and :func:`write_twin_sensors` write into through forks, and
        that the caller commits).
    """
    scene = load_scene(scene_path)
    shash = config_hash(scene)
    times = _scene_times(scene_path, shash, start, days)
    run = Archive(archive_url, "a").begin(f"twin {scene.id} from {start}, {days} day(s)")
    arc = run.archive
    arc.ensure_site(scene.site)
    site = scene.site.id
    for cam in scene.cameras:
        inst = instrument_config(scene, cam)
        w, h = cam.image_size
        arc.ensure_image_cube(site, inst, times, height=h, width=w,
                              preview_size=_preview_shape(h, w))
        _ensure_truth_templates(arc, site, scene, cam, shash)
        # the model and fixed pattern only: the per-pixel view is made when a block renders
        fixed = _fixed(scene_path, shash, cam.id)
        arc.write_product(site, f"truth_camera/{cam.id}", xr.Dataset(attrs={
            "camera_model": camera_model(cam).to_json(), "camera": cam.id,
            "scene_config_hash": shash}))
        if fixed is not None:
            arc.write_product(site, f"truth_dark/{cam.id}", xr.Dataset({"dark": (
                ("y", "x"), fixed[0], {"units": "counts", "long_name": "dark bias"})}))
            arc.write_product(site, f"truth_flat/{cam.id}", xr.Dataset({"flat": (
                ("y", "x"), fixed[1], {"units": "1",
                                       "long_name": "flat field: PRNU x vignetting"})}))
    iso = [t.isoformat() for t in times]
    blocks = [{"times": iso[i: i + block_size]} for i in range(0, len(iso), block_size)]
    arc.update_attrs("", {"twin_scene": json.loads(scene.model_dump_json())})
    return {"scene_hash": shash, "n_times": len(times), "blocks": blocks,
            "days": sorted({t.date().isoformat() for t in times}), "run": run}


def _ensure_truth_templates(arc: Archive, site: str, scene: TwinScene, cam, shash: str) -> None:
    """Create the per-image truth products of a camera, or extend them with the image cube.

    The products share the cube's slots: slot i of the cube is row i of
    ``truth_cloud_class/<camera>`` and ``truth_sun_px/<camera>``. Rows are valid where the
    cube's ledger marks the image as done.
    """
    w, h = cam.image_size
    specs = {
        f"truth_cloud_class/{cam.id}": {
            "cloud_class": ((h, w), "uint8", 255, {
                "units": "1", "long_name": "true cloud class (0 clear, 1 thin, 2 thick, "
                "255 not sky)", "flag_values": [0, 1, 2, 255],
                "flag_meanings": "clear thin_cloud thick_cloud not_sky"}),
        },
        f"truth_cloud_base/{cam.id}": {
            "cloud_base_height": ((h, w), "float32", np.nan, {
                "units": "m", "standard_name": "cloud_base_altitude",
                "long_name": "true base of the lowest cloud on the pixel's ray, above the site "
                             "origin (NaN: clear or not sky)"}),
        },
        f"truth_sun_px/{cam.id}": {
            "sun_x": ((), "float64", np.nan, {
                "units": "px", "long_name": "true sun centre column (NaN: not in view)"}),
            "sun_y": ((), "float64", np.nan, {
                "units": "px", "long_name": "true sun centre row (NaN: not in view)"}),
        },
    }
    for name, variables in specs.items():
        try:
            arc.ensure_slot_product(site, name, cam.id, variables, attrs={
                "scene": scene.id, "scene_config_hash": shash, "camera": cam.id})
        except ValueError as exc:
            raise SkycastError(f"{exc}; generate into a new archive") from None


def render_block(archive_url: str, scene_path: str, times: list[str], *,
                 fork: ArchiveFork | None = None, cameras: list[str] | None = None,
                 overwrite: bool = False) -> dict:
    """Render, merge and write every camera's images and per-image truth for ``times``.

    The sky state (sun, clear sky, cloud layers) is computed once per time and shared by the
    cameras. Images the archive marks as finished are skipped unless ``overwrite``. Writes go
    into ``fork`` (a share of the run :func:`plan_twin` opened) when given.

    Returns ``{"written", "skipped", "fork"}`` (counts of images, the fork to merge).
    """
    from skycast.imaging import encode, pipeline, tonemap

    _single_threaded_in_workers()
    scene = load_scene(scene_path)
    shash = config_hash(scene)
    world = _world(scene_path, shash)
    cams = cameras or [c.id for c in scene.cameras]
    site = scene.site.id
    arc = Archive(archive_url, "a", fork=fork)
    idx = pd.DatetimeIndex([pd.Timestamp(t) for t in times])
    tns = to_ns(idx, source="render_block times")
    sol = world.solar_and_clearsky(idx)
    info = {}
    for cid in cams:
        # slots and ledger read once per block
        pos = {int(t): i for i, t in enumerate(arc.image_times(site, cid).astype("int64"))}
        missing = [k for k, t in enumerate(tns) if int(t) not in pos]
        if missing:
            raise KeyError(f"{archive_url}: no image slot for {idx[missing[0]].isoformat()} of "
                           f"{cid}; run the plan (plan_twin) first")
        slots = np.asarray([pos[int(t)] for t in tns])
        done = arc.image_ledger(site, cid).done_mask()
        info[cid] = (slots, done, arc.preview_shape(site, cid), _camera(scene_path, shash, cid))
    written = skipped = 0
    for i, t in enumerate(idx):
        todo = [c for c in cams if overwrite or not info[c][1][info[c][0][i]]]
        skipped += len(cams) - len(todo)
        if not todo:
            continue
        state = world.state(t, solar=sol.loc[t])
        for cid in todo:
            slots, _, (ph, pw), (view, fixed) = info[cid]
            slot = int(slots[i])
            cam = view.camera
            fr = render_frame(view, state, scene, fixed=fixed)
            arc.write_product_slot(site, f"truth_cloud_class/{cid}", slot,
                                   cloud_class=fr.cloud_class)
            arc.write_product_slot(site, f"truth_cloud_base/{cid}", slot,
                                   cloud_base_height=fr.cloud_base_m)
            arc.write_product_slot(site, f"truth_sun_px/{cid}", slot, sun_x=fr.sun_xy[0],
                                   sun_y=fr.sun_xy[1])
            if cam.kind == "usi":
                rad = pipeline.process_raw_bracket(
                    np.stack(fr.raw), cam.exposure_times_s, bayer_pattern=cam.bayer_pattern,
                    full_scale=4095, dark=fixed[0], flat=fixed[1])
                if cam.quantisation is not None:
                    codes, scale = pipeline.noise_bounded_codes(
                        rad, cam.exposure_times_s, cam.quantisation, full_scale=4095,
                        bayer_pattern=cam.bayer_pattern)
                    method = "raw-hdr+noise-bounded"
                else:
                    codes, scale = encode.to_uint16(rad)
                    method = "raw-hdr"
                prev = tonemap.preview(rad, size=(pw, ph))
            else:
                codes, scale, prev, method = fr.raw.astype(np.uint16), 1.0, fr.raw, "single-8bit"
            if prev.shape[:2] != (ph, pw):
                import cv2

                prev = cv2.resize(prev, (pw, ph), interpolation=cv2.INTER_AREA)
            arc.write_image(site, cid, t, codes, scale_factor=scale,
                            preview=prev, provenance={"source": "twin", "scene": scene.id,
                                                      "scene_config_hash": shash,
                                                      "method": method})
            written += 1
    return {"written": written, "skipped": skipped, "fork": fork}


def write_twin_sensors(archive_url: str, scene_path: str, start: str, days: int, *,
                       fork: ArchiveFork | None = None) -> dict:
    """Compute and write station/plant/ceilometer records and the layer truth, day by day.

    Writes go into ``fork`` (a share of the run :func:`plan_twin` opened) when given.
    """
    scene = load_scene(scene_path)
    shash = config_hash(scene)
    world = _world(scene_path, shash)
    times = _scene_times(scene_path, shash, start, days)
    site = scene.site.id
    arc = Archive(archive_url, "a", fork=fork)
    n = 0
    parts_layers = []
    for day in sorted({t.normalize() for t in times}):
        tday = times[(times >= day) & (times < day + pd.Timedelta(days=1))]
        if len(tday) == 0:
            continue
        ds = sensor_records(world, tday)
        arc.write_sensors(site, SENSOR_NETWORK, ds, provenance={
            "source": "twin", "scene": scene.id, "scene_config_hash": shash})
        n += len(tday)
        tt = tday[:: max(1, len(tday) // 200)]
        sol = world.solar_and_clearsky(tt)  # one call for the day, not one per time
        # the layers as point snapshots: the table takes each layer's cover share, which they
        # give without the grid's optical depth (LayerField.cover_fraction_at, the same values)
        states = [world.state(t, solar=sol.loc[t], points=True) for t in tt]
        if states:
            parts_layers.append(layer_tables(states).assign_coords(
                time=("time", to_datetime64(tt, source="twin sensor times"),
                      {"timezone": "UTC"})))
    if parts_layers and scene.layers:
        lay = xr.concat(parts_layers, dim="time")
        lay.attrs.update({"scene": scene.id, "scene_config_hash": shash})
        arc.write_product(site, "truth_layers", lay)
    if scene.ceilometers:
        sens = arc.sensors(site, SENSOR_NETWORK)
        ids = [c.id for c in scene.ceilometers]
        ceil = sens[["cloud_base_height"]].sel(station=ids).load()
        arc.write_product(site, "truth_ceilometer", ceil)
    return {"times": n, "stations": len(scene.stations), "plants": len(scene.plants),
            "fork": fork}


render_block_task = task(render_block, name="twin-render-block", retries=2,
                         retry_condition_fn=transient_io_error)
write_twin_sensors_task = task(write_twin_sensors, name="twin-sensors", retries=1,
                               retry_condition_fn=transient_io_error)


def scene_path_checked(path: str) -> str:
    """The scene path as a string, checking that a local file exists."""
    if "://" not in str(path) and not Path(path).is_file():
        raise ConfigError(f"{path}: scene file not found")
    return str(path)


def _finished_times(archive_url: str, scene_path: str, fork: ArchiveFork) -> set[int]:
    """Times (ns since the epoch, UTC) whose images every camera of the scene has finished
    (the image ledgers, read once)."""
    scene = load_scene(scene_path)
    arc = Archive(archive_url, "a", fork=fork)
    out: set[int] | None = None
    for cam in scene.cameras:
        t = arc.image_times(scene.site.id, cam.id).astype("int64")
        ok = set(t[arc.image_ledger(scene.site.id, cam.id).done_mask()[: len(t)]].tolist())
        out = ok if out is None else out & ok
    return out or set()


def run_twin_generate_local(scene_path: str, archive_url: str, start: str, days: int = 1, *,
                            overwrite: bool = False, block_size: int = 20,
                            on_block=None) -> dict:
    """The same work as the flow, in this process, without Prefect or Dask (for debugging).

    ``on_block(done, total)``, if given, is called after each rendered block (progress bars).
    """
    import time

    t0 = time.perf_counter()
    plan = plan_twin(archive_url, scene_path, start, days, block_size=block_size)
    run = plan["run"]
    fork = run.fork()  # one process: one share of the run serves every block
    n = 0
    # blocks whose images are all finished (a rerun, the nightly ingest of a rendered day)
    # are skipped here: the ledgers are read once, not once per block
    done = None if overwrite else _finished_times(archive_url, scene_path, fork)
    for i, b in enumerate(plan["blocks"]):
        if done is None or not done.issuperset(
                to_ns(pd.DatetimeIndex(b["times"]), source="twin block times").tolist()):
            n += render_block(archive_url, scene_path, b["times"], fork=fork,
                              overwrite=overwrite)["written"]
        if on_block is not None:
            on_block(i + 1, len(plan["blocks"]))
    sens = write_twin_sensors(archive_url, scene_path, start, days, fork=fork)
    run.merge([fork])
    run.commit()
    return {"times": plan["n_times"], "images_written": n, "blocks": len(plan["blocks"]),
            "sensor_times": sens["times"], "seconds": round(time.perf_counter() - t0, 1)}
