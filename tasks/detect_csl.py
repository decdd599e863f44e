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


def _reader(arc: Archive, site: str, instrument: str, ds, positions=None):
    """``read(i)``: radiance of the ``i``-th image of the time-sorted view ``ds``
    (:meth:`Archive.images`), its chunk read straight from the cube at the view's ``slot``
    (the same values as ``ds["image"].isel(time=i)``, without a lazy-array graph per image).
    ``positions``: the ``i`` that will be read, whose scale factors are then read in one go
    (each a metadata and chunk read otherwise)."""
    g = arc.root[f"{site}/images/{instrument}"]
    image, scale = g["image"], g["scale_factor"]  # opened once: each costs a metadata read
    slots = ds["slot"].values
    known: dict[int, np.ndarray] = {}
    if positions is not None and len(positions):
        want = np.unique(np.asarray(slots)[np.asarray(positions, np.int64)].astype(np.int64))
        known = dict(zip(want.tolist(), np.asarray(scale.oindex[want]), strict=True))

    def read(i: int) -> np.ndarray:
        s = int(slots[i])
        return decode_radiance(image[s], known[s] if s in known else scale[s])

    return read


def _obstruction_accumulator(n_slots: int, fov: np.ndarray, *, encoding: str,
                             max_images: int):
    """An empty :class:`~skycast.detect.obstruction.ObstructionAccumulator` of the static
    obstruction mask and the positions (into the ``n_slots`` images of the days, sorted) of the
    up to ``max_images`` images spread over them that it is found from (clear or not: the sky
    has to vary)."""
    from skycast.detect.obstruction import ObstructionAccumulator

    acc = ObstructionAccumulator(fov.shape, fov, encoding=encoding)
    if n_slots == 0:
        return acc, frozenset()
    pick = np.unique(np.linspace(0, n_slots - 1, min(max_images, n_slots)).astype(int))
    return acc, frozenset(int(k) for k in pick)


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
    (:func:`skycast.detect.csl_library.is_clear_image`). The static obstruction mask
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
    from skycast.detect.sky_region import shadowband_mask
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
    if sel:  # the cube slot of the first image (the view is time-sorted, the cube need not be)
        enc = _encoding(arc, site, instrument, int(ds["slot"].values[sel[0]]))
    else:
        enc = old.encoding if old is not None else "linear"
    inst_cfg = arc.instrument_config(site, instrument)
    is_tsi = inst_cfg is not None and inst_cfg.kind == "tsi"
    lib = empty_library(instrument, enc, calibration_id=cal_id)
    read = _reader(arc, site, instrument, ds, positions=sel)
    zs, azs = (sun_position(to_utc(times, source="image times", timezone="UTC"), cfg.latitude,
                            cfg.longitude, cfg.altitude_m) if len(sel)
               else (np.array([]), np.array([])))
    sky_base = np.isfinite(zen) if sky_static is None else (np.isfinite(zen) & sky_static)
    sky_base.flags.writeable = False  # shared by the images' masks (never written in place)
    fov = np.isfinite(zen) & (zen < 90.0)
    if sky_config is not None:
        fov &= sky_config
    acc, pick = _obstruction_accumulator(len(sel), fov, encoding=enc,
                                         max_images=obstruction_images)
    # one pass over the days' images, each decoded once: the library's clear images (in time
    # order, up to max_images) and the obstruction mask's spread images (in time order), the
    # same images added to each in the same order as two separate passes would
    added, last_pick = 0, max(pick, default=-1)
    for k, i in enumerate(sel):
        want_lib = added < max_images and not (np.isfinite(clear[k]) and not clear[k])
        want_obs = k in pick
        if not (want_lib or want_obs):
            if added >= max_images and k > last_pick:
                break
            continue
        img = read(int(i))
        band = shadowband_mask(zen, az, float(azs[k])) if is_tsi else None
        chi = vv.scattering_deg(zs[k], azs[k])
        if want_lib:
            sky = sky_base if band is None else sky_base & ~band
            if np.isfinite(clear[k]) or is_clear_image(img, sky=sky, scattering_deg=chi,
                                                       zenith_deg=zen, encoding=enc):
                lib.add_image(img, zen, az, float(zs[k]), float(azs[k]), sky=sky,
                              day=t_all[i].strftime("%Y-%m-%d"), view=vv,
                              scattering_deg=chi)
                added += 1
        if want_obs:
            valid = chi > 10.0  # sun and its glare
            if band is not None:
                valid &= ~band
            acc.add(img, valid=valid)
    if added == 0 and old is None:
        raise BadInputError(f"{archive}:{site}/{instrument}", f"no clear images in {start}.."
                            f"{end} ({source}): the clear-sky library needs clear periods")
    new = lib if old is None else (old.merge(lib) if added else old)
    if old is None:
        new.version = 1
    obst = acc.mask()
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
