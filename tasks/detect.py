"""Cloud-detection tasks: archived images to the cloud class product and the clear-sky library
(folders of plain images: :mod:`skycast.tasks.detect_folder`).

Plain functions take archive URIs, ids, ISO times and folder paths (never arrays) and are what
the Prefect tasks below wrap; the command line's local engine calls them directly.

Products written (``docs/DETECT.md``):

- ``/<site>/products/cloud_class/<instrument>``: ``cloud_class (time, y, x)`` uint8 (0 clear,
  1 thin, 2 thick, 255 not sky) chunked one image per chunk on the image cube's own time axis
  (slot i = row i), and ``cloud_fraction``, ``thin_fraction``, ``thick_fraction (time)``
  float32 [1] (NaN where not detected); attributes ``method``, ``csl_version``,
  ``calibration_id``, ``encoding``; a ledger marks finished images.
- ``/<site>/products/csl/<instrument>``: the clear-sky library
  (:meth:`skycast.detect.csl_library.ClearSkyLibrary.to_dataset`) with ``version`` and ``source_days``.
"""

from __future__ import annotations

import json
import time as _time
from functools import lru_cache

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.image_cube import read_slots
from skycast.tasks.lazy_tasks import lazy_tasks
from skycast.times import to_utc, to_utc_timestamp

__all__ = ["CLASS_PRODUCT", "CSL_PRODUCT", "plan_detect", "detect_slots", "build_csl",
           "load_csl"]

CLASS_PRODUCT = "cloud_class"
CSL_PRODUCT = "csl"


# -- geometry and encoding of an archived camera -----------------------------------------------

def _encoding(arc: Archive, site: str, instrument: str, slot: int) -> str:
    return arc.image_encoding(site, instrument, slot=slot)


def detection_camera(arc: Archive, site: str, instrument: str, at=None, *,
                     camera: str | None = None):
    """The :class:`~skycast.storage.cameras.ArchiveCamera` detection maps ``instrument`` with
    (:func:`camera_geometry`'s choice), or None where there is none (``auto`` only)."""
    from skycast.storage.cameras import camera_for

    if camera is not None and camera != "auto":
        if camera == "truth":
            raise BadInputError(f"{arc.url}:{site}/{instrument}", "detection through the twin's "
                                "true camera is not stored (the class product is blind): use "
                                "camera calibration, nominal or auto")
        return camera_for(arc, site, instrument, camera, at=at)
    try:
        return camera_for(arc, site, instrument, "auto", at=at)
    except BadInputError:
        return None


def camera_geometry(arc: Archive, site: str, instrument: str, at=None, *,
                    camera: str | None = None):
    """(CameraModel, calibration id) of an instrument: the stored calibration valid at ``at``,
    else the nominal camera of its instrument config (id ``nominal``), else (None, None).
    Never the twin's true camera (:func:`skycast.storage.cameras.camera_for`).

    ``camera`` names the source instead (``calibration`` or ``nominal``, as a comparison
    experiment does; :func:`~skycast.storage.cameras.camera_for`); then a missing source is an
    error, never another source. ``truth`` is refused: detection names no truth camera (a
    stored calibration seeded from truth is another matter: :func:`class_product_name`)."""
    cam = detection_camera(arc, site, instrument, at, camera=camera)
    return (None, None) if cam is None else (cam.model, cam.calibration_id)


def class_product_name(instrument: str, assisted=()) -> str:
    """``cloud_class/<instrument>``; ``cloud_class/<instrument>_truth`` when the sky mask came
    from a calibration seeded from the twin's truth (``assisted``, :mod:`skycast.truth`)."""
    from skycast.truth import truth_product_name

    return truth_product_name(f"{CLASS_PRODUCT}/{instrument}", assisted)


def csl_product_name(instrument: str, assisted=()) -> str:
    """``csl/<instrument>``, with ``_truth`` like :func:`class_product_name` (the clear-sky
    library holds pixel zenith and scattering angles of the camera model)."""
    from skycast.truth import truth_product_name

    return truth_product_name(f"{CSL_PRODUCT}/{instrument}", assisted)


def _assisted(cam) -> list[str]:
    return sorted(cam.truth_assisted) if cam is not None else []


def camera_source_of(calibration_id: str | None) -> str:
    """``calibration``, ``nominal`` or ``none``: the ``camera_source`` a product states."""
    if not calibration_id:
        return "none"
    return "nominal" if calibration_id == "nominal" else "calibration"


@lru_cache(maxsize=8)
def _view(model_json: str, h: int, w: int):
    """(zenith, azimuth) [deg] of every pixel, NaN beyond 90 deg, and their
    :class:`~skycast.geometry.rays.ViewVectors` (cached per camera model: read-only)."""
    from skycast.camera.model import CameraModel
    from skycast.geometry.rays import ViewVectors

    m = CameraModel.from_dict(json.loads(model_json))
    zen, az = m.view_directions(h, w)
    zen = np.where(np.isfinite(zen) & (zen < 90), zen, np.nan).astype(np.float32)
    az = np.where(np.isfinite(zen), az, np.nan).astype(np.float32)
    zen.flags.writeable = az.flags.writeable = False  # cached: shared by every caller
    return zen, az, ViewVectors(zen, az)


def _site_latlon(arc: Archive, site: str):
    cfg = arc.site_config(site)
    if cfg is None:
        raise BadInputError(f"{arc.url}:{site}", "the site has no stored config (latitude, "
                            "longitude): solar geometry is unknown")
    return cfg


def _static_sky(arc: Archive, site: str, instrument: str, shape, *,
                found: bool = True, csl: str | None = None,
                csl_ds: xr.Dataset | None = None) -> np.ndarray | None:
    """The static sky mask of an instrument, if any: not in the instrument config's
    obstruction mask (non-zero = obstructed) and, with ``found``, not in the obstruction mask
    found from its images and stored with its clear-sky library (``static_obstruction``; the
    product ``csl``, default ``csl/<instrument>``; ``csl_ds``: that product already read)."""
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
        stored = _stored_obstruction(arc, site, instrument, csl, ds=csl_ds)
        if stored is not None and stored.shape == tuple(shape):
            sky = ~stored if sky is None else (sky & ~stored)
    return sky


def _stored_obstruction(arc: Archive, site: str, instrument: str,
                        csl: str | None = None, *, ds: xr.Dataset | None = None
                        ) -> np.ndarray | None:
    """The obstruction mask stored with the instrument's clear-sky library (product ``csl``,
    default ``csl/<instrument>``; ``ds``: that product already read), or None."""
    if ds is None:
        try:
            ds = arc.product(site, csl or csl_product_name(instrument))
        except KeyError:
            return None
    if "static_obstruction" not in ds:
        return None
    return np.asarray(ds["static_obstruction"].values) > 0


def method_options(method: str, *, model: str | None = None) -> dict:
    """Keyword options a method needs from storage: the learned models for ``learned`` and
    ``learned_hdr`` (:func:`skycast.storage.models.load_learned_model`): the model file
    ``model`` when given (e.g. one trained by ``skycast detect-train --sources ...``), else
    the shipped one."""
    if method in ("learned", "learned_hdr"):
        from skycast.storage.models import SHIPPED_HDR_MODEL, SHIPPED_MODEL, load_learned_model

        return {"model": load_learned_model(
            model, name=SHIPPED_HDR_MODEL if method == "learned_hdr" else SHIPPED_MODEL)}
    return {}


# -- the clear-sky library ---------------------------------------------------------------------

def load_csl(archive: str, site: str, instrument: str, name: str | None = None):
    """The stored clear-sky library of an instrument (product ``name``, default
    ``csl/<instrument>``), or None."""
    return _library_of(_csl_dataset(Archive(archive, "r"), site,
                                    name or csl_product_name(instrument)))


def _csl_dataset(arc: Archive, site: str, name: str) -> xr.Dataset | None:
    """The clear-sky library product ``name`` read into memory (the library and the
    obstruction mask stored with it), or None."""
    try:
        return arc.product(site, name).load()
    except KeyError:
        return None


def _library_of(ds: xr.Dataset | None):
    """The :class:`~skycast.detect.csl.ClearSkyLibrary` of a product read by
    :func:`_csl_dataset` (None for None)."""
    from skycast.detect.csl import ClearSkyLibrary

    return None if ds is None else ClearSkyLibrary.from_dataset(ds)


# -- archive detection -------------------------------------------------------------------------

def plan_detect(archive: str, site: str, instrument: str, start: str | None = None,
                end: str | None = None, *, method: str = "auto", overwrite: bool = False,
                block_size: int = 10, camera: str | None = None) -> dict:
    """Create (or extend) the cloud class product and return the blocks of slots to detect.

    ``method="auto"`` is ``csl`` where the instrument has a stored clear-sky library and a
    geometry, ``adaptive`` otherwise. The product is ``cloud_class/<instrument>``, or
    ``cloud_class/<instrument>_truth`` when the camera valid at ``start`` (the latest without
    one) is a calibration seeded from the twin's truth (:func:`class_product_name`).
    Returns ``{"method", "product", "blocks", "n", "n_images", "shape"}`` (and
    ``truth_assisted``): ``n`` slots still to detect, ``n_images`` stored images in the window.
    """
    import dask.array as dsa

    from skycast.detect.interface import get_method, needs_geometry

    arc = Archive(archive, "a")
    if instrument not in arc.instruments(site):
        raise BadInputError(f"{archive}:{site}", f"no images of {instrument!r} (have "
                            f"{arc.instruments(site)})")
    cam = detection_camera(arc, site, instrument, at=_utc_or_none(start), camera=camera)
    assisted = _assisted(cam)
    csl_name = csl_product_name(instrument, assisted)
    if method == "auto":
        method = "csl" if (cam is not None and load_csl(archive, site, instrument, csl_name)) \
            else "adaptive"  # skycast.detect.interface.auto_method's rule for an archive
    get_method(method)  # unknown names fail here, listing the valid ones
    if needs_geometry(method):
        if cam is None:
            raise BadInputError(f"{archive}:{site}/{instrument}", f"method {method} needs a "
                                "calibration (solar geometry); none is stored")
        if method == "csl" and load_csl(archive, site, instrument, csl_name) is None:
            raise BadInputError(f"{archive}:{site}/{instrument}", "method csl needs a "
                                "clear-sky library: build it with --csl-days START..END")
    cube_t = arc.image_times(site, instrument)
    img = arc.root[f"{site}/images/{instrument}/image"]
    h, w = int(img.shape[1]), int(img.shape[2])
    name = class_product_name(instrument, assisted)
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
    n_images = int(ok.sum())  # stored images in the window, detected before or not
    if not overwrite:
        ok &= ~done_prod
    slots = [int(i) for i in np.flatnonzero(ok)]
    blocks = [slots[i:i + block_size] for i in range(0, len(slots), block_size)]
    return {"method": method, "product": name, "blocks": blocks, "n": len(slots),
            "n_images": n_images, "shape": [h, w],
            **({"truth_assisted": assisted} if assisted else {})}


def _utc_or_none(t):
    """``t`` as a UTC timestamp (naive = UTC), None for None."""
    from skycast.times import to_utc_timestamp

    return None if t is None else to_utc_timestamp(t, source="start", timezone="UTC")


def detect_slots(archive: str, site: str, instrument: str, slots: list[int], *,
                 method: str, options: dict | None = None,
                 camera: str | None = None) -> dict:
    """Detect clouds in the archived images at ``slots`` and write each image's region of the
    cloud class product (chunk-aligned: a rerun rewrites exactly these chunks), all in one
    commit.

    The product is the one :func:`plan_detect` made for the camera valid at the first slot
    (``cloud_class/<instrument>_truth`` through a calibration seeded from truth); a block whose
    camera would name another product than the plan's is refused.
    Returns ``{"written", "seconds", "method", "calibration_id", "product"}``.
    """
    from skycast.camera.solar import sun_position
    from skycast.detect.interface import needs_geometry

    t0 = _time.perf_counter()
    arc = Archive(archive, "a")
    g = arc.root[f"{site}/images/{instrument}"]
    h, w = int(g["image"].shape[1]), int(g["image"].shape[2])
    times = pd.DatetimeIndex(arc.image_times(site, instrument)[slots])
    cfg = arc.site_config(site)
    cam = detection_camera(arc, site, instrument, at=to_utc_timestamp(
        times[0], source="image time", timezone="UTC") if len(times) else None, camera=camera)
    model, cal_id = (None, None) if cam is None else (cam.model, cam.calibration_id)
    assisted = _assisted(cam)
    name, csl_name = class_product_name(instrument, assisted), csl_product_name(instrument,
                                                                                assisted)
    if not arc._has(f"{site}/products/{name}"):
        raise BadInputError(f"{archive}:{site}/{instrument}", f"no {name} product for slots "
                            f"{slots[:1]}..{slots[-1:]}: their camera ({cal_id}) is not the one "
                            "the detection was planned with (a calibration seeded from the "
                            "twin's truth and a blind one in one window?): plan the windows "
                            "apart")
    # the library's product read once: the library and the obstruction mask stored with it
    csl_ds = _csl_dataset(arc, site, csl_name)
    lib = _library_of(csl_ds) if method == "csl" else None
    geo_needed = needs_geometry(method)
    zen = az = vv = None
    if model is not None:
        zen, az, vv = _view(model.to_json(), h, w)
    if geo_needed and (zen is None or cfg is None):
        raise BadInputError(f"{archive}:{site}/{instrument}",
                            f"method {method} needs a calibration and the site position")
    sky_static = _static_sky(arc, site, instrument, (h, w), csl=csl_name, csl_ds=csl_ds)
    if zen is not None:
        sky_base = np.isfinite(zen) if sky_static is None else np.isfinite(zen) & sky_static
    else:
        sky_base = sky_static
    if cfg is not None and len(times):
        zs, azs = sun_position(to_utc(times, source="image times", timezone="UTC"),
                               cfg.latitude, cfg.longitude, cfg.altitude_m)
    else:
        zs = azs = np.full(len(times), np.nan)
    inst = arc.instrument_config(site, instrument)
    written = 0
    reader = read_slots(g, slots)  # the block's scale factors and encodings in one read each
    # one commit for the block: its images' rows and ledger marks appear together or not at all
    with arc.transaction(f"detect {site}/{instrument} slots {slots[:1]}..{slots[-1:]}"):
        run: list[tuple[int, xr.Dataset]] = []  # consecutive slots, written as one region
        for k, slot in enumerate(slots):
            if run and slot != run[-1][0] + 1:
                written += _write_run(arc, site, name, run)
                run = []
            run.append((slot, _detect_one(reader, slot, method, options, lib,
                                          enc=reader.encoding(slot), zen=zen,
                                          az=az, vv=vv, zs=float(zs[k]), azs=float(azs[k]),
                                          cal_id=cal_id, sky_base=sky_base, inst=inst)))
        if run:
            written += _write_run(arc, site, name, run)
    return {"written": written, "seconds": round(_time.perf_counter() - t0, 2),
            "method": method, "calibration_id": cal_id, "product": name}


def _write_run(arc: Archive, site: str, name: str, run: list[tuple[int, xr.Dataset]]) -> int:
    """Write the rows of consecutive slots as one region (the caller's transaction)."""
    if len(run) > 1:  # the rows stacked (what xr.concat along time gives, without its cost)
        first = run[0][1]
        part = xr.Dataset({v: (first[v].dims, np.concatenate([p[v].values for _, p in run]))
                           for v in first.data_vars})
    else:
        part = run[0][1]
    arc.write_product(site, name, part, region={"time": slice(run[0][0], run[-1][0] + 1)})
    return len(run)


def _detect_one(reader, slot: int, method: str, options: dict | None, lib, *, enc: str, zen, az,
                zs: float, azs: float, cal_id, sky_base, inst, vv=None) -> xr.Dataset:
    """Detect one archived image: its row of the class product (the per-image step,
    :func:`skycast.detect.frame.detect_frame`)."""
    from skycast.detect.frame import detect_frame
    from skycast.detect.interface import SolarGeometry

    img = reader.radiance(slot)
    geometry = None
    if zen is not None and np.isfinite(zs):
        geometry = SolarGeometry(zen, az, zs, azs, cal_id, view=vv)
    kw = {**method_options(method), **(options or {})}
    if method == "csl":
        kw["library"] = lib
    fr = detect_frame(img, encoding=enc, sky=sky_base, geometry=geometry, method=method,
                      method_options=kw, shadowband=inst is not None and inst.kind == "tsi",
                      ratio=False)  # the product stores the classes and fractions only
    cls = fr.classes
    part = xr.Dataset({
        "cloud_class": (("time", "y", "x"), cls[None]),
        "cloud_fraction": ("time", np.array([fr.cloud_fraction["total"]], np.float32)),
        "thin_fraction": ("time", np.array([fr.cloud_fraction["thin"]], np.float32)),
        "thick_fraction": ("time", np.array([fr.cloud_fraction["thick"]], np.float32)),
        "csl_version": ("time", np.array([lib.version if lib is not None else -1], np.int32)),
    })
    return part


def finish_detect(archive: str, site: str, instrument: str, *, method: str,
                  camera: str | None = None, start: str | None = None) -> dict:
    """Record provenance on the product (method, library version, calibration id): the
    product :func:`plan_detect` made for the same ``camera`` and ``start``."""
    from skycast import __version__
    from skycast.truth import truth_attrs

    arc = Archive(archive, "a")
    # the camera the sky mask came from (camera_geometry's choice)
    cam = detection_camera(arc, site, instrument, at=_utc_or_none(start), camera=camera)
    cal_id, assisted = (None, []) if cam is None else (cam.calibration_id, _assisted(cam))
    name = class_product_name(instrument, assisted)
    lib = load_csl(archive, site, instrument, csl_product_name(instrument, assisted)) \
        if method == "csl" else None
    prov = {"method": method, "csl_version": lib.version if lib is not None else None,
            "calibration_id": cal_id, "code_version": __version__}
    prov["camera_source"] = camera_source_of(cal_id)
    if assisted:  # a calibration seeded from the twin's true camera (bench --seed-calibration)
        prov["truth_assisted"] = assisted
    arc.update_attrs(f"{site}/products/{name}", {
        "method": method, "csl_version": prov["csl_version"] or -1,
        "calibration_id": cal_id or "", "camera_source": prov["camera_source"],
        "provenance": json.dumps(prov, sort_keys=True), **truth_attrs(assisted)})
    done = int(arc.product_ledger(site, name).done_mask().sum())
    return {**prov, "product": name, "images_done": done}


# --- Prefect tasks ----------------------------------------------------------------------------

from skycast.tasks.detect_csl import build_csl  # noqa: E402  (re-exported; it reads the above)

__getattr__ = lazy_tasks(  # the Prefect tasks, made on first use (skycast.tasks.lazy_tasks)
    globals(),
    plan_detect_task=(plan_detect, {"name": "detect-plan", "retries": 1}),
    detect_slots_task=(detect_slots, {"name": "detect-images", "retries": 1,
                                      "retry_delay_seconds": 2}),
    build_csl_task=(build_csl, {"name": "detect-build-csl", "retries": 1}),
    finish_detect_task=(finish_detect, {"name": "detect-finish"}),
)

__all__ += ["finish_detect", "camera_geometry", "camera_source_of", "method_options",
            "detection_camera", "class_product_name", "csl_product_name"]
