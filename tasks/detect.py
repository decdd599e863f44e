"""Cloud-detection tasks: archived images to the cloud class product, the clear-sky library,
and folders of plain images to class-mask PNGs.

Plain functions take archive URIs, ids, ISO times and folder paths (never arrays) and are what
the Prefect tasks below wrap; the command line's local engine calls them directly.

Products written (``docs/DETECT.md``):

- ``/<site>/products/cloud_class/<instrument>``: ``cloud_class (time, y, x)`` uint8 (0 clear,
  1 thin, 2 thick, 255 not sky) chunked one image per chunk on the image cube's own time axis
  (slot i = row i), and ``cloud_fraction``, ``thin_fraction``, ``thick_fraction (time)``
  float32 [1] (NaN where not detected); attributes ``method``, ``csl_version``,
  ``calibration_id``, ``encoding``; a ledger marks finished images.
- ``/<site>/products/csl/<instrument>``: the clear-sky library
  (:meth:`skycast.detect.csl.ClearSkyLibrary.to_dataset`) with ``version`` and ``source_days``.
"""

from __future__ import annotations

import json
import time as _time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
from prefect import task

from skycast.errors import BadInputError
from skycast.storage.archive import Archive

__all__ = ["CLASS_PRODUCT", "CSL_PRODUCT", "plan_detect", "detect_slots", "build_csl",
           "load_csl", "detect_folder", "plan_detect_task", "detect_slots_task",
           "build_csl_task"]

CLASS_PRODUCT = "cloud_class"
CSL_PRODUCT = "csl"


# -- geometry and encoding of an archived camera -----------------------------------------------

def _encoding(arc: Archive, site: str, instrument: str, slot: int) -> str:
    prov = arc.root[f"{site}/images/{instrument}/provenance"][slot]
    try:
        method = json.loads(str(prov) or "{}").get("method", "")
    except json.JSONDecodeError:
        method = ""
    return "display" if method == "single-8bit" else "linear"


def camera_geometry(arc: Archive, site: str, instrument: str, at=None, *,
                    camera: str | None = None):
    """(CameraModel, calibration id) of an instrument: the stored calibration valid at ``at``,
    else the twin's true camera (id ``twin-truth``), else (None, None).

    ``camera`` names the source instead (``calibration``, ``nominal``: the instrument
    config's geometry, id ``nominal``; ``truth``: id ``twin-truth``), as a comparison
    experiment does; then a missing source is an error, never another source."""
    from skycast.camera.model import CameraModel
    from skycast.storage.calibrations import list_calibrations, load_calibration

    if camera is not None:
        from skycast.tasks.forecast_inputs import camera_model

        at_ns = None if at is None else pd.Timestamp(at).value
        model, desc = camera_model(arc, site, instrument, camera, at_ns)
        return model, {"nominal": "nominal", "truth": "twin-truth"}.get(
            camera, desc.removeprefix("calibration "))

    try:
        if list_calibrations(arc, site, instrument):
            model, entry = load_calibration(arc, site, instrument, at=at)
            return model, entry.get("id")
    except (KeyError, BadInputError):
        pass
    try:
        attrs = arc.product(site, f"truth_camera/{instrument}").attrs
        return CameraModel.from_dict(json.loads(attrs["camera_model"])), "twin-truth"
    except KeyError:
        return None, None


@lru_cache(maxsize=8)
def _view(model_json: str, h: int, w: int):
    from skycast.camera.model import CameraModel

    m = CameraModel.from_dict(json.loads(model_json))
    zen, az = m.view_directions(h, w)
    zen = np.where(np.isfinite(zen) & (zen < 90), zen, np.nan).astype(np.float32)
    az = np.where(np.isfinite(zen), az, np.nan).astype(np.float32)
    zen.flags.writeable = az.flags.writeable = False  # cached: shared by every caller
    return zen, az


def _site_latlon(arc: Archive, site: str):
    cfg = arc.site_config(site)
    if cfg is None:
        raise BadInputError(f"{arc.url}:{site}", "the site has no stored config (latitude, "
                            "longitude): solar geometry is unknown")
    return cfg


def _static_sky(arc: Archive, site: str, instrument: str, shape, *,
                found: bool = True) -> np.ndarray | None:
    """The static sky mask of an instrument, if any: not in the instrument config's
    obstruction mask (non-zero = obstructed) and, with ``found``, not in the obstruction mask
    found from its images and stored with its clear-sky library (``static_obstruction``)."""
    inst = arc.instrument_config(site, instrument)
    sky = None
    if inst is not None and inst.obstruction_mask:
        from skycast.storage.folder_images import read_sky_mask

        obstructed = read_sky_mask(inst.obstruction_mask)
        if obstructed.shape != tuple(shape):
            raise BadInputError(inst.obstruction_mask, f"obstruction mask {obstructed.shape} "
                                f"does not match the images {tuple(shape)}")
        sky = ~obstructed
    if found:
        stored = _stored_obstruction(arc, site, instrument)
        if stored is not None and stored.shape == tuple(shape):
            sky = ~stored if sky is None else (sky & ~stored)
    return sky


def _stored_obstruction(arc: Archive, site: str, instrument: str) -> np.ndarray | None:
    """The obstruction mask stored with the instrument's clear-sky library, or None."""
    try:
        ds = arc.product(site, f"{CSL_PRODUCT}/{instrument}")
    except KeyError:
        return None
    if "static_obstruction" not in ds:
        return None
    return np.asarray(ds["static_obstruction"].values) > 0


def _find_obstructions(ds, slots, zen, az, zs, azs, *, encoding: str, is_tsi: bool,
                       fov: np.ndarray, max_images: int):
    """The static obstruction mask (:mod:`skycast.detect.obstruction`) from up to
    ``max_images`` images spread over ``slots`` (clear or not: the sky has to vary)."""
    from skycast.detect.obstruction import ObstructionAccumulator
    from skycast.detect.sky_region import shadowband_mask
    from skycast.geometry.rays import scattering_angle_deg

    acc = ObstructionAccumulator(fov.shape, fov, encoding=encoding)
    if len(slots) == 0:
        return acc.mask()
    pick = np.unique(np.linspace(0, len(slots) - 1, min(max_images, len(slots))).astype(int))
    for k in pick:
        i = int(slots[k])
        img = np.asarray(ds["image"].isel(time=i).values, dtype=np.float32)
        img = img * np.float32(ds["scale_factor"].isel(time=i).values)
        valid = scattering_angle_deg(zen, az, zs[k], azs[k]) > 10.0  # sun and its glare
        if is_tsi:
            valid &= ~shadowband_mask(zen, az, float(azs[k]))
        acc.add(img, valid=valid)
    return acc.mask()


def method_options(method: str) -> dict:
    """Keyword options a method needs from storage: the shipped learned models for
    ``learned`` and ``learned_hdr`` (:func:`skycast.storage.models.load_learned_model`)."""
    if method in ("learned", "learned_hdr"):
        from skycast.storage.models import SHIPPED_HDR_MODEL, SHIPPED_MODEL, load_learned_model

        return {"model": load_learned_model(
            name=SHIPPED_HDR_MODEL if method == "learned_hdr" else SHIPPED_MODEL)}
    return {}


# -- the clear-sky library ---------------------------------------------------------------------

def load_csl(archive: str, site: str, instrument: str):
    """The stored clear-sky library of an instrument, or None."""
    from skycast.detect.csl import ClearSkyLibrary

    arc = Archive(archive, "r")
    try:
        ds = arc.product(site, f"{CSL_PRODUCT}/{instrument}").load()
    except KeyError:
        return None
    return ClearSkyLibrary.from_dataset(ds)


def _clear_slots_from_sensors(arc: Archive, site: str, times: np.ndarray) -> np.ndarray | None:
    """Clear image times from a sensor network with ``ghi`` and ``ghi_clear`` (median over
    stations, nearest sample within 60 s): float array, 1 clear, 0 not, NaN where no sample is
    near; None when the site has no such network."""
    from skycast.detect.csl import clear_times_from_sensors

    for net in arc.networks(site):
        ds = arc.sensors(site, net)
        if "ghi" not in ds or "ghi_clear" not in ds:
            continue
        kt = (ds["ghi"] / ds["ghi_clear"]).median("station").load()
        clear = clear_times_from_sensors(kt.values)
        st = pd.DatetimeIndex(kt["time"].values)
        idx = st.get_indexer(pd.DatetimeIndex(times), method="nearest",
                             tolerance=pd.Timedelta(seconds=60))
        known = (idx >= 0) & np.isfinite(kt.values[np.maximum(idx, 0)])
        return np.where(known, clear[np.maximum(idx, 0)].astype(float), np.nan)
    return None


def build_csl(archive: str, site: str, instrument: str, start: str, end: str, *,
              max_images: int = 200, obstruction_images: int = 60) -> dict:
    """Build (or refresh) the clear-sky library of an instrument from the clear images of the
    UTC days ``start``..``end`` and store it (version + 1; days already in it are skipped).

    Clear images are found from the site's clear-sky index where a sensor network has ``ghi``
    and ``ghi_clear`` near the image time, otherwise from the images
    (:func:`skycast.detect.csl.is_clear_image`). The static obstruction mask
    (:mod:`skycast.detect.obstruction`) is found from up to ``obstruction_images`` images of
    the same days, clear or not, and stored with the library (variable ``static_obstruction
    (y, x)``, 1 = obstructed); the detection then leaves those pixels out (255). With too few
    images or a sky that hardly varied the stored mask is kept.
    Returns ``{"version", "source_days", "images_added", "clear_source", "obstruction"}``.
    """
    from skycast.camera.solar import sun_position
    from skycast.detect.csl import empty_library, is_clear_image
    from skycast.geometry.rays import scattering_angle_deg

    arc = Archive(archive, "r")
    ds = arc.images(site, instrument)
    t_all = pd.DatetimeIndex(ds["time"].values)
    t0 = pd.Timestamp(start)
    t1 = pd.Timestamp(end) + pd.Timedelta(days=1)
    sel = np.flatnonzero((t_all >= t0) & (t_all < t1))
    old = load_csl(archive, site, instrument)
    days_done = set(old.source_days) if old is not None else set()
    sel = [i for i in sel if t_all[i].strftime("%Y-%m-%d") not in days_done]
    model, cal_id = camera_geometry(arc, site, instrument, at=t0.tz_localize("UTC"))
    if model is None:
        raise BadInputError(f"{archive}:{site}/{instrument}", "no calibration: the clear-sky "
                            "library needs pixel zenith and azimuth (run skycast calibrate)")
    h, w = ds.sizes["y"], ds.sizes["x"]
    zen, az = _view(model.to_json(), h, w)
    sky_static = _static_sky(arc, site, instrument, (h, w))
    sky_config = _static_sky(arc, site, instrument, (h, w), found=False)
    cfg = _site_latlon(arc, site)
    times = t_all[sel]
    clear = _clear_slots_from_sensors(arc, site, times.to_numpy()) if len(sel) else None
    if clear is None:
        clear = np.full(len(sel), np.nan)
    n_sens = int(np.isfinite(clear).sum())
    source = ("sensors" if n_sens == len(sel) else "images" if n_sens == 0 else
              "sensors+images")
    cube_t = arc.image_times(site, instrument)
    if sel:
        enc = _encoding(arc, site, instrument,
                        int(np.searchsorted(cube_t, t_all[sel[0]].to_datetime64())))
    else:
        enc = old.encoding if old is not None else "linear"
    inst_cfg = arc.instrument_config(site, instrument)
    is_tsi = inst_cfg is not None and inst_cfg.kind == "tsi"
    from skycast.detect.sky_region import shadowband_mask

    lib = empty_library(instrument, enc, calibration_id=cal_id)
    zs, azs = sun_position(times.tz_localize("UTC"), cfg.latitude, cfg.longitude,
                           cfg.altitude_m) if len(sel) else (np.array([]), np.array([]))
    added = 0
    for k, i in enumerate(sel):
        if added >= max_images:
            break
        if np.isfinite(clear[k]) and not clear[k]:
            continue
        img = np.asarray(ds["image"].isel(time=int(i)).values, dtype=np.float32)
        img = img * np.float32(ds["scale_factor"].isel(time=int(i)).values)
        sky = np.isfinite(zen) if sky_static is None else (np.isfinite(zen) & sky_static)
        if is_tsi:
            sky = sky & ~shadowband_mask(zen, az, float(azs[k]))
        if not np.isfinite(clear[k]):
            chi = scattering_angle_deg(zen, az, zs[k], azs[k])
            if not is_clear_image(img, sky=sky, scattering_deg=chi, zenith_deg=zen,
                                  encoding=enc):
                continue
        lib.add_image(img, zen, az, float(zs[k]), float(azs[k]), sky=sky,
                      day=t_all[i].strftime("%Y-%m-%d"))
        added += 1
    if added == 0 and old is None:
        raise BadInputError(f"{archive}:{site}/{instrument}", f"no clear images in {start}.."
                            f"{end} ({source}): the clear-sky library needs clear periods")
    new = lib if old is None else (old.merge(lib) if added else old)
    if old is None:
        new.version = 1
    fov = np.isfinite(zen) & (zen < 90.0)
    if sky_config is not None:
        fov &= sky_config
    obst = _find_obstructions(ds, sel, zen, az, zs, azs, encoding=enc, is_tsi=is_tsi,
                              fov=fov, max_images=obstruction_images)
    stored = _stored_obstruction(arc, site, instrument)
    mask = obst.obstructed if "static" in obst.rules or stored is None else stored
    if new is not old:
        out = new.to_dataset()
        out["static_obstruction"] = (("y", "x"), mask.astype(np.uint8), {
            "units": "1", "long_name": "static obstruction found from the images (1)",
            "images": int(obst.n_images), "rules": ",".join(obst.rules)})
        Archive(archive, "a").write_product(site, f"{CSL_PRODUCT}/{instrument}",
                                            out, provenance={
                                                "source": f"clear images {start}..{end}",
                                                "clear_source": source,
                                                "calibration_id": cal_id})
    return {"version": new.version, "source_days": new.source_days, "images_added": added,
            "clear_source": source,
            "obstruction": {"fraction": float(mask.sum() / max(int(fov.sum()), 1)),
                            "images": obst.n_images, "rules": list(obst.rules),
                            "notes": obst.notes}}


# -- archive detection -------------------------------------------------------------------------

def plan_detect(archive: str, site: str, instrument: str, start: str | None = None,
                end: str | None = None, *, method: str = "auto", overwrite: bool = False,
                block_size: int = 10, camera: str | None = None) -> dict:
    """Create (or extend) the cloud class product and return the blocks of slots to detect.

    ``method="auto"`` is ``csl`` where the instrument has a stored clear-sky library and a
    geometry, the default method (``hyta``) otherwise. Returns ``{"method", "slots" (blocks), "n", "shape"}``.
    """
    import dask.array as dsa

    from skycast.detect.interface import DEFAULT_METHOD, get_method, needs_geometry

    arc = Archive(archive, "a")
    if instrument not in arc.instruments(site):
        raise BadInputError(f"{archive}:{site}", f"no images of {instrument!r} (have "
                            f"{arc.instruments(site)})")
    if method == "auto":
        model, _ = camera_geometry(arc, site, instrument, camera=camera)
        method = "csl" if (model is not None and load_csl(archive, site, instrument)) else \
            DEFAULT_METHOD
    get_method(method)  # unknown names fail here, listing the valid ones
    if needs_geometry(method):
        if camera_geometry(arc, site, instrument, camera=camera)[0] is None:
            raise BadInputError(f"{archive}:{site}/{instrument}", f"method {method} needs a "
                                "calibration (solar geometry); none is stored")
        if method == "csl" and load_csl(archive, site, instrument) is None:
            raise BadInputError(f"{archive}:{site}/{instrument}", "method csl needs a "
                                "clear-sky library: build it with --csl-days START..END")
    cube_t = arc.image_times(site, instrument)
    img = arc.root[f"{site}/images/{instrument}/image"]
    h, w = int(img.shape[1]), int(img.shape[2])
    name = f"{CLASS_PRODUCT}/{instrument}"
    path = f"{site}/products/{name}"
    nt = len(cube_t)
    if not arc._has(path):
        f32 = {"units": "1"}
        tmpl = xr.Dataset({
            "cloud_class": (("time", "y", "x"), dsa.full((nt, h, w), 255, dtype="uint8",
                                                          chunks=(1, h, w)), {
                "units": "1", "long_name": "cloud class (0 clear, 1 thin, 2 thick, 255 not "
                "sky)", "flag_values": [0, 1, 2, 255],
                "flag_meanings": "clear thin_cloud thick_cloud not_sky"}),
            "cloud_fraction": ("time", dsa.full(nt, np.nan, dtype="float32", chunks=1),
                               {**f32, "long_name": "cloud fraction of the sky (thin + thick)"}),
            "thin_fraction": ("time", dsa.full(nt, np.nan, dtype="float32", chunks=1),
                              {**f32, "long_name": "thin-cloud fraction of the sky"}),
            "thick_fraction": ("time", dsa.full(nt, np.nan, dtype="float32", chunks=1),
                               {**f32, "long_name": "thick-cloud fraction of the sky"}),
            "csl_version": ("time", dsa.full(nt, -1, dtype="int32", chunks=1),
                            {"units": "1", "long_name": "clear-sky library version used "
                             "(-1: none)"}),
        }, coords={"time": ("time", cube_t, {"timezone": "UTC"})},
            attrs={"instrument": instrument, "method": method})
        tmpl["time"].encoding = {"units": "nanoseconds since 1970-01-01", "dtype": "int64"}
        arc.write_product_template(site, name, tmpl)
    else:
        have = int(arc.root[path]["time"].shape[0])
        if have < nt:  # the image cube grew: extend the product on the same slots
            with arc.transaction(f"extend {path}"):  # arc.root is writable inside it
                g = arc.root[path]
                for v in ("cloud_class", "cloud_fraction", "thin_fraction", "thick_fraction",
                          "csl_version", "time"):
                    a = g[v]
                    a.resize((nt, *a.shape[1:]))
                g["time"][have:] = cube_t[have:].astype("datetime64[ns]").astype("int64")
                arc.product_ledger(site, name).resize(nt)
    done_img = arc.image_ledger(site, instrument).done_mask()[:nt]
    done_prod = arc.product_ledger(site, name).done_mask()[:nt]
    tt = pd.DatetimeIndex(cube_t)
    ok = done_img.copy()
    if start:
        ok &= tt >= pd.Timestamp(start)
    if end:
        ok &= tt < pd.Timestamp(end) + pd.Timedelta(days=1)
    if not overwrite:
        ok &= ~done_prod
    slots = [int(i) for i in np.flatnonzero(ok)]
    blocks = [slots[i:i + block_size] for i in range(0, len(slots), block_size)]
    return {"method": method, "blocks": blocks, "n": len(slots), "shape": [h, w]}


def detect_slots(archive: str, site: str, instrument: str, slots: list[int], *,
                 method: str, options: dict | None = None,
                 camera: str | None = None) -> dict:
    """Detect clouds in the archived images at ``slots`` and write each image's region of the
    cloud class product (chunk-aligned: a rerun rewrites exactly these chunks), all in one
    commit.

    Returns ``{"written", "seconds", "method"}``.
    """
    from skycast.camera.solar import sun_position
    from skycast.detect.interface import needs_geometry

    t0 = _time.perf_counter()
    arc = Archive(archive, "a")
    name = f"{CLASS_PRODUCT}/{instrument}"
    g = arc.root[f"{site}/images/{instrument}"]
    h, w = int(g["image"].shape[1]), int(g["image"].shape[2])
    times = pd.DatetimeIndex(arc.image_times(site, instrument)[slots])
    cfg = arc.site_config(site)
    model, cal_id = camera_geometry(arc, site, instrument, at=times[0].tz_localize("UTC")
                                    if len(times) else None, camera=camera)
    lib = load_csl(archive, site, instrument) if method == "csl" else None
    geo_needed = needs_geometry(method)
    zen = az = None
    if model is not None:
        zen, az = _view(model.to_json(), h, w)
    if geo_needed and (zen is None or cfg is None):
        raise BadInputError(f"{archive}:{site}/{instrument}",
                            f"method {method} needs a calibration and the site position")
    sky_static = _static_sky(arc, site, instrument, (h, w))
    if zen is not None:
        sky_base = np.isfinite(zen) if sky_static is None else np.isfinite(zen) & sky_static
    else:
        sky_base = sky_static
    if cfg is not None and len(times):
        zs, azs = sun_position(times.tz_localize("UTC"), cfg.latitude, cfg.longitude,
                               cfg.altitude_m)
    else:
        zs = azs = np.full(len(times), np.nan)
    inst = arc.instrument_config(site, instrument)
    written = 0
    # one commit for the block: its images' rows and ledger marks appear together or not at all
    with arc.transaction(f"detect {site}/{instrument} slots {slots[:1]}..{slots[-1:]}"):
        run: list[tuple[int, xr.Dataset]] = []  # consecutive slots, written as one region
        for k, slot in enumerate(slots):
            if run and slot != run[-1][0] + 1:
                written += _write_run(arc, site, name, run)
                run = []
            run.append((slot, _detect_one(g, slot, method, options, lib,
                                          enc=_encoding(arc, site, instrument, slot), zen=zen,
                                          az=az, zs=float(zs[k]), azs=float(azs[k]),
                                          cal_id=cal_id, sky_base=sky_base, inst=inst)))
        if run:
            written += _write_run(arc, site, name, run)
    return {"written": written, "seconds": round(_time.perf_counter() - t0, 2),
            "method": method, "calibration_id": cal_id}


def _write_run(arc: Archive, site: str, name: str, run: list[tuple[int, xr.Dataset]]) -> int:
    """Write the rows of consecutive slots as one region (the caller's transaction)."""
    part = xr.concat([p for _, p in run], dim="time") if len(run) > 1 else run[0][1]
    arc.write_product(site, name, part, region={"time": slice(run[0][0], run[-1][0] + 1)})
    return len(run)


def _detect_one(g, slot: int, method: str, options: dict | None, lib, *, enc: str, zen, az,
                zs: float, azs: float, cal_id, sky_base, inst) -> xr.Dataset:
    """Detect one archived image: its row of the class product."""
    from skycast.detect.interface import SolarGeometry, cloud_fraction, detect

    codes = np.asarray(g["image"][slot])
    img = codes.astype(np.float32)
    if enc == "linear":
        img *= np.float32(g["scale_factor"][slot])
        img[codes == 65535] = np.nan
    geometry = None
    sky = sky_base
    if zen is not None and np.isfinite(zs):
        geometry = SolarGeometry(zen, az, zs, azs, cal_id)
        if inst is not None and inst.kind == "tsi":
            from skycast.detect.sky_region import shadowband_mask

            band = shadowband_mask(zen, az, azs)
            sky = ~band if sky is None else sky & ~band
    if sky is None:  # no calibration: find the sky from the image itself
        from skycast.detect.sky_region import find_sky_region

        sky = find_sky_region(img, encoding=enc).sky
    kw = {**method_options(method), **(options or {})}
    if method == "csl":
        kw["library"] = lib
    cls = detect(img, method, sky=sky, encoding=enc, geometry=geometry, **kw)
    cf = cloud_fraction(cls)
    part = xr.Dataset({
        "cloud_class": (("time", "y", "x"), cls[None]),
        "cloud_fraction": ("time", np.array([cf["total"]], np.float32)),
        "thin_fraction": ("time", np.array([cf["thin"]], np.float32)),
        "thick_fraction": ("time", np.array([cf["thick"]], np.float32)),
        "csl_version": ("time", np.array([lib.version if lib is not None else -1], np.int32)),
    })
    return part


def finish_detect(archive: str, site: str, instrument: str, *, method: str,
                  camera: str | None = None) -> dict:
    """Record provenance on the product (method, library version, calibration id)."""
    from skycast import __version__

    arc = Archive(archive, "a")
    lib = load_csl(archive, site, instrument) if method == "csl" else None
    _, cal_id = camera_geometry(arc, site, instrument, camera=camera)
    prov = {"method": method, "csl_version": lib.version if lib is not None else None,
            "calibration_id": cal_id, "code_version": __version__}
    if camera is not None:
        prov["camera_source"] = camera
        if camera == "truth":
            prov["truth_assisted"] = ["camera"]
    arc.update_attrs(f"{site}/products/{CLASS_PRODUCT}/{instrument}", {
        "method": method, "csl_version": prov["csl_version"] or -1,
        "calibration_id": cal_id or "", "provenance": json.dumps(prov, sort_keys=True),
        **({"camera_source": camera} if camera is not None else {})})
    done = int(arc.product_ledger(site, f"{CLASS_PRODUCT}/{instrument}").done_mask().sum())
    return {**prov, "images_done": done}


# -- folder mode -------------------------------------------------------------------------------

def detect_folder(images_dir: str, out_dir: str, *, method: str | None = None,
                  sky_mask: str | None = None, skip_bad: bool = False,
                  on_image=None) -> dict:
    """Classify every JPEG / PNG image of a folder and write ``OUT/<stem>.png`` class masks.

    Each image is an 8-bit RGB sky image from any camera; whether it is a whole fisheye frame
    or a sky patch, its sky circle, sun and obstructions are found from the image
    (:func:`skycast.detect.sky_region.find_sky_region`) unless ``sky_mask`` (a PNG, non-zero
    = sky, the images' size) is given. Methods needing solar geometry are refused.

    Returns ``{"method", "written", "skipped" [{file, reason}], "images" [{file, kind,
    cloud_fraction, thin_fraction, thick_fraction, seconds}], "seconds"}``.

    Raises
    ------
    BadInputError
        Duplicate stems; a bad image when not ``skip_bad``; a method that needs geometry.
    """
    from skycast.detect.interface import (
        DEFAULT_METHOD,
        GeometryRequiredError,
        cloud_fraction,
        detect,
        needs_geometry,
    )
    from skycast.detect.sky_region import find_sky_region
    from skycast.storage.folder_images import (
        list_folder_images,
        read_rgb8,
        read_sky_mask,
        write_class_png,
    )

    method = method or DEFAULT_METHOD
    if needs_geometry(method):
        raise GeometryRequiredError(f"--method {method}", "needs a calibration and solar "
                                    "geometry, which a plain folder of images does not have; "
                                    "use a method without geometry (learned, hyta, rbr, nrbr, "
                                    "saturation)")
    files = list_folder_images(images_dir)
    opts = method_options(method)
    fixed_sky = read_sky_mask(sky_mask) if sky_mask else None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = _time.perf_counter()
    images, skipped = [], []
    for f in files:
        t1 = _time.perf_counter()
        try:
            rgb, alpha = read_rgb8(f)
            if fixed_sky is not None:
                if fixed_sky.shape != rgb.shape[:2]:
                    raise BadInputError(str(f), f"image {rgb.shape[1]}x{rgb.shape[0]} px does "
                                        f"not match the sky mask {fixed_sky.shape[1]}x"
                                        f"{fixed_sky.shape[0]} px")
                sky, kind = fixed_sky, "mask"
            else:
                reg = find_sky_region(rgb)
                sky, kind = reg.sky, reg.kind
            if alpha is not None:
                sky = sky & alpha
            cls = detect(rgb, method, sky=sky, encoding="display", **opts)
        except BadInputError as exc:
            if not skip_bad:
                raise
            skipped.append({"file": str(f), "reason": exc.reason})
            continue
        write_class_png(out / f"{f.stem}.png", cls)
        cf = cloud_fraction(cls)
        rec = {"file": str(f), "out": str(out / f"{f.stem}.png"), "kind": kind,
               "width": int(rgb.shape[1]), "height": int(rgb.shape[0]),
               "cloud_fraction": cf["total"], "thin_fraction": cf["thin"],
               "thick_fraction": cf["thick"], "seconds": round(_time.perf_counter() - t1, 3)}
        images.append(rec)
        if on_image is not None:
            on_image(rec)
    if not images and skipped:
        raise BadInputError(str(images_dir), f"none of the {len(files)} images could be "
                            f"classified; first: {skipped[0]['file']}: {skipped[0]['reason']}")
    return {"method": method, "written": len(images), "skipped": skipped, "images": images,
            "seconds": round(_time.perf_counter() - t0, 2)}


# --- Prefect tasks ----------------------------------------------------------------------------

plan_detect_task = task(plan_detect, name="detect-plan", retries=1)
detect_slots_task = task(detect_slots, name="detect-images", retries=1, retry_delay_seconds=2)
build_csl_task = task(build_csl, name="detect-build-csl", retries=1)
finish_detect_task = task(finish_detect, name="detect-finish")

__all__ += ["finish_detect", "finish_detect_task", "camera_geometry", "method_options"]
