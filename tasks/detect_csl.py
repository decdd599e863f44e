"""The clear-sky library build of the cloud-detection tasks (:mod:`skycast.tasks.detect`, which
re-exports :func:`build_csl` and wraps it as ``build_csl_task``): the clear images of some days
into ``/<site>/products/csl/<instrument>`` with the static obstruction mask (``docs/DETECT.md``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.image_cube import decode_radiance
from skycast.times import to_utc, to_utc_timestamp

__all__ = ["build_csl"]


def _reader(arc: Archive, site: str, instrument: str, ds):
    """``read(i)``: radiance of the ``i``-th image of the time-sorted view ``ds``
    (:meth:`Archive.images`), its chunk read straight from the cube at the view's ``slot``
    (the same values as ``ds["image"].isel(time=i)``, without a lazy-array graph per image)."""
    g = arc.root[f"{site}/images/{instrument}"]
    image, scale = g["image"], g["scale_factor"]  # opened once: each costs a metadata read
    slots = ds["slot"].values

    def read(i: int) -> np.ndarray:
        s = int(slots[i])
        return decode_radiance(image[s], scale[s])

    return read


def _find_obstructions(read, slots, zen, az, zs, azs, *, encoding: str, is_tsi: bool,
                       fov: np.ndarray, max_images: int):
    """The static obstruction mask (:mod:`skycast.detect.obstruction`) from up to
    ``max_images`` images spread over ``slots`` (clear or not: the sky has to vary);
    ``read(i)`` gives the radiance of image ``i`` (:func:`_reader`)."""
    from skycast.detect.obstruction import ObstructionAccumulator
    from skycast.detect.sky_region import shadowband_mask
    from skycast.geometry.rays import ViewVectors

    vv = ViewVectors(zen, az)
    acc = ObstructionAccumulator(fov.shape, fov, encoding=encoding)
    if len(slots) == 0:
        return acc.mask()
    pick = np.unique(np.linspace(0, len(slots) - 1, min(max_images, len(slots))).astype(int))
    for k in pick:
        i = int(slots[k])
        img = read(i)
        valid = vv.scattering_deg(zs[k], azs[k]) > 10.0  # sun and its glare
        if is_tsi:
            valid &= ~shadowband_mask(zen, az, float(azs[k]))
        acc.add(img, valid=valid)
    return acc.mask()


def _clear_slots_from_sensors(arc: Archive, site: str, times: np.ndarray) -> np.ndarray | None:
    """Clear image times from a sensor network with ``ghi`` and ``ghi_clear`` (median over
    stations, nearest sample within 60 s): float array, 1 clear, 0 not, NaN where no sample is
    near; None when the site has no such network."""
    from skycast.detect.csl import clear_images_from_sensors
    from skycast.forecast.baselines import clear_sky_index

    for net in arc.networks(site):
        ds = arc.sensors(site, net)
        if "ghi" not in ds or "ghi_clear" not in ds:
            continue
        g = ds["ghi"].transpose("time", "station").load()
        kt = clear_sky_index(g.values, ds["ghi_clear"].transpose(*g.dims).values)
        return clear_images_from_sensors(
            np.asarray(g["time"].values, "datetime64[ns]").astype(np.int64), kt,
            np.asarray(times, "datetime64[ns]").astype(np.int64))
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
    Through a calibration seeded from the twin's truth the library is ``csl/<instrument>_truth``
    (:func:`csl_product_name`) and marked ``truth_assisted``.
    Returns ``{"product", "version", "source_days", "images_added", "clear_source",
    "obstruction"}`` (and ``truth_assisted``).
    """
    from skycast.camera.solar import sun_position
    from skycast.detect.csl import empty_library, is_clear_image
    from skycast.tasks.detect import (
        _assisted,
        _encoding,
        _site_latlon,
        _static_sky,
        _stored_obstruction,
        _view,
        csl_product_name,
        detection_camera,
        load_csl,
    )

    arc = Archive(archive, "r")
    ds = arc.images(site, instrument)
    t_all = pd.DatetimeIndex(ds["time"].values)
    t0 = pd.Timestamp(start)
    t1 = pd.Timestamp(end) + pd.Timedelta(days=1)
    sel = np.flatnonzero((t_all >= t0) & (t_all < t1))
    cam = detection_camera(arc, site, instrument,
                           at=to_utc_timestamp(t0, source="start", timezone="UTC"))
    if cam is None:
        raise BadInputError(f"{archive}:{site}/{instrument}", "no calibration: the clear-sky "
                            "library needs pixel zenith and azimuth (run skycast calibrate)")
    model, cal_id, assisted = cam.model, cam.calibration_id, _assisted(cam)
    csl_name = csl_product_name(instrument, assisted)
    old = load_csl(archive, site, instrument, csl_name)
    days_done = set(old.source_days) if old is not None else set()
    sel = [i for i in sel if t_all[i].strftime("%Y-%m-%d") not in days_done]
    h, w = ds.sizes["y"], ds.sizes["x"]
    zen, az, vv = _view(model.to_json(), h, w)
    sky_static = _static_sky(arc, site, instrument, (h, w), csl=csl_name)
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
    read = _reader(arc, site, instrument, ds)
    zs, azs = (sun_position(to_utc(times, source="image times", timezone="UTC"), cfg.latitude,
                            cfg.longitude, cfg.altitude_m) if len(sel)
               else (np.array([]), np.array([])))
    added = 0
    sky_base = np.isfinite(zen) if sky_static is None else (np.isfinite(zen) & sky_static)
    sky_base.flags.writeable = False  # shared by the images' masks (never written in place)
    for k, i in enumerate(sel):
        if added >= max_images:
            break
        if np.isfinite(clear[k]) and not clear[k]:
            continue
        img = read(int(i))
        sky = sky_base
        if is_tsi:
            sky = sky & ~shadowband_mask(zen, az, float(azs[k]))
        if not np.isfinite(clear[k]):
            chi = vv.scattering_deg(zs[k], azs[k])
            if not is_clear_image(img, sky=sky, scattering_deg=chi, zenith_deg=zen,
                                  encoding=enc):
                continue
        lib.add_image(img, zen, az, float(zs[k]), float(azs[k]), sky=sky,
                      day=t_all[i].strftime("%Y-%m-%d"), view=vv)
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
    obst = _find_obstructions(read, sel, zen, az, zs, azs, encoding=enc, is_tsi=is_tsi,
                              fov=fov, max_images=obstruction_images)
    stored = _stored_obstruction(arc, site, instrument, csl_name)
    mask = obst.obstructed if "static" in obst.rules or stored is None else stored
    if new is not old:
        out = new.to_dataset()
        out["static_obstruction"] = (("y", "x"), mask.astype(np.uint8), {
            "units": "1", "long_name": "static obstruction found from the images (1)",
            "images": int(obst.n_images), "rules": ",".join(obst.rules)})
        from skycast.truth import truth_attrs

        out.attrs.update(truth_attrs(assisted))
        Archive(archive, "a").write_product(site, csl_name, out, provenance={
            "source": f"clear images {start}..{end}", "clear_source": source,
            "calibration_id": cal_id, **({"truth_assisted": assisted} if assisted else {})})
    return {"product": csl_name, "version": new.version, "source_days": new.source_days,
            "images_added": added, "clear_source": source,
            **({"truth_assisted": assisted} if assisted else {}),
            "obstruction": {"fraction": float(mask.sum() / max(int(fov.sum()), 1)),
                            "images": obst.n_images, "rules": list(obst.rules),
                            "notes": obst.notes}}
