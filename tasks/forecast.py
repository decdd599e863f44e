"""Forecast tasks over an archive: plan blocks of issue times, forecast each block, write the
product ``/<site>/products/forecast/<instrument>``.

Plain functions take an archive URI, ids, ISO times, a domain path and method names (no arrays
cross a task boundary); the Prefect tasks at the bottom wrap them.

- :func:`plan_forecast`: the image times of a window (at most one issue per
  ``issue_every_s``), cut into blocks;
- :func:`forecast_block`: for every issue time of a block, the cloud classes of the image on
  the cloud map at the issue's cloud height (eq. 6.1), the filtered motion, and the forecast of
  the chosen method (:mod:`skycast.forecast.interface`) with the baselines beside it; the
  block's cube is written to a scratch Zarr store and its path returned;
- :func:`finish_forecast`: the blocks in time order written as the product in one
  ``Archive.write_product`` (one transaction: readers see the old product or the new one), and
  a summary. The scratch stores are removed afterwards.

Where inputs come from (camera, classes, height, motion, measurements) is
:mod:`skycast.tasks.forecast_inputs`; a whole run in one process (its options, plan and
provenance) is :mod:`skycast.tasks.forecast_run`.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from prefect import task

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.products import concat_rows
from skycast.tasks.threads import single_threaded_in_dask_worker
from skycast.times import to_utc

__all__ = ["plan_forecast", "forecast_block", "finish_forecast", "product_name",
           "forecast_block_task", "finish_forecast_task", "DEFAULT_BASELINES",
           "load_sensor_span"]

DEFAULT_BASELINES = ("persistence", "smart_persistence", "window_mean_kt", "statistics")
MAX_ZENITH_DEG = 75.0


def product_name(instrument: str, truth_assisted: tuple[str, ...] | list[str] = ()) -> str:
    """``forecast/<instrument>``, with ``_truth`` when any input came from the twin's truth
    (:func:`skycast.truth.truth_product_name`)."""
    from skycast.truth import truth_product_name

    return truth_product_name(f"forecast/{instrument}", truth_assisted)


def _window_ns(start: str | None, end: str | None) -> tuple[int | None, int | None]:
    a = None if start is None else int(to_utc(start, source="start", timezone="UTC")[0].value)
    b = None if end is None else int(to_utc(end, source="end", timezone="UTC")[0].value)
    if a is not None and b is not None and b < a:
        raise BadInputError("window", f"end {end} is before start {start}")
    return a, b


def plan_forecast(archive: str, site: str, instrument: str, start: str | None = None,
                  end: str | None = None, *, classes: str = "product",
                  issue_every_s: float | None = None, block_size: int = 60,
                  camera: str = "auto", shared: dict | None = None) -> list[list[str]]:
    """Blocks of ISO issue times: the images of ``[start, end]``, at most one per
    ``issue_every_s`` (None: every image); those of ``cloud_class/<instrument>_truth`` where
    ``camera`` (at ``start``) is mapped with truth and detection wrote one
    (:func:`skycast.tasks.forecast_inputs.class_product`). ``shared``: the image times are
    kept there for the run's blocks (:func:`forecast_block`)."""
    from skycast.storage.cameras import camera_for
    from skycast.tasks.forecast_inputs import frame_times

    arc = Archive(archive, "r")
    a, b = _window_ns(start, end)
    try:
        tr = bool(camera_for(arc, site, instrument, camera,
                             at=None if a is None else pd.Timestamp(a, tz="UTC")).truth_assisted)
    except BadInputError:  # no camera: the forecast itself says so
        tr = False
    t = _Memo(shared)(("frame_times", instrument, classes, tr),
                      lambda: frame_times(arc, site, instrument, classes, truth=tr))
    if a is not None:
        t = t[t >= a]
    if b is not None:
        t = t[t <= b]
    if issue_every_s:
        keep, last = [], None
        for x in t:
            if last is None or x - last >= issue_every_s * 1e9 - 1:
                keep.append(x)
                last = x
        t = np.asarray(keep, np.int64)
    if t.size == 0:
        raise BadInputError(f"{archive}:{site}/{instrument}", f"no images in the window "
                            f"{start}..{end} to issue forecasts at")
    iso = [pd.Timestamp(int(x), tz="UTC").isoformat() for x in t]
    return [iso[i: i + block_size] for i in range(0, len(iso), block_size)]


def forecast_block(archive: str, site: str, instrument: str, times: list[str], *,
                   domain: str, scratch_dir: str, method: str = "raytrace",
                   baselines: tuple[str, ...] = DEFAULT_BASELINES, classes: str = "product",
                   camera: str = "auto", height: str | float = "auto",
                   height_m: float | None = None, network: str | None = None,
                   horizons_s: list[float] | None = None, map_px: int = 256,
                   step_s: float = 30.0, transposition: str = "haydavies",
                   shadow_maps: bool = False, snapshot_every: int = 0,
                   linke_turbidity: float | None = None,
                   method_options: dict | None = None, steer_lag_s: float = 180.0,
                   shared: dict | None = None, in_memory: bool = False) -> dict:
    """Forecast one block of issue times; returns ``{"path", "n_issues", "flags", ...}``.

    ``in_memory``: the block's dataset is returned as ``"dataset"`` (``"path"`` None) instead
    of written to a scratch store (:func:`run_forecast_local`: one process holds every block;
    a cluster's blocks travel as stores).

    ``shared``: a dict kept across the blocks of one run in one process
    (:func:`run_forecast_local`): what does not depend on the block's issue times (the domain,
    the height, motion and class sources, the image times) is read into it once, and the
    sensor window of the whole run (``shared["sensors"]``, :func:`load_sensor_span`) is sliced
    to each block's own window; each issue sees the same data as without it.

    ``steer_lag_s``: with the motion product's resolved layers, each issue advects with the
    pooled or a layer's motion, whichever carries the thick cloud of the image this long before
    onto the issue's image best (:func:`skycast.forecast.steering.choose_velocity`; 0: the
    pooled motion always).

    ``method_options`` are passed to the ray-trace method (for example ``unknown_fill``,
    ``nowcast_anchor``: :func:`skycast.forecast.interface.forecast_raytrace`)."""
    from skycast.detect.interface import cloud_fraction
    from skycast.forecast.baselines import ClearSky
    from skycast.forecast.cube import forecast_dataset
    from skycast.forecast.interface import ForecastInputs, get_method
    from skycast.forecast.raytrace import (
        ISSUE_FLAGS,
        CloudObservation,
        cloud_map_from_classes,
        horizons_grid,
    )
    from skycast.forecast.steering import VelocityChooser, ordered_candidates
    from skycast.forecast.targets import grid_from_domain, targets_from_domain
    from skycast.storage.cameras import camera_for
    from skycast.tasks import forecast_inputs as fi
    from skycast.truth import truth_assisted, truth_attrs

    single_threaded_in_dask_worker()
    memo = _Memo(shared)
    arc = memo("archive", lambda: Archive(archive, "r"))

    def _site_domain():
        cfg_site = arc.site_config(site)
        if cfg_site is None:
            raise BadInputError(f"{archive}:{site}", "the site has no configuration "
                                "(position): the sun and the clear sky need it")
        dom, ground_m = fi.resolve_geo_domain(fi.load_domain(domain), cfg_site)
        grid = grid_from_domain(dom, altitude_m=ground_m)
        return cfg_site, grid, targets_from_domain(dom, grid)

    cfg_site, grid, targets = memo(("domain", domain), _site_domain)
    cs = memo(("clear_sky", linke_turbidity),
              lambda: ClearSky(cfg_site.latitude, cfg_site.longitude, cfg_site.altitude_m,
                               linke_turbidity=linke_turbidity))
    h = np.asarray(horizons_s if horizons_s is not None else horizons_grid(), float)
    issues = np.array([int(pd.Timestamp(x).value) for x in times], np.int64)
    kt_window = 7200.0
    t_hist, kt, basis, sources = fi.measured_kt(arc, site, targets, cs,
                                                int(issues[0] - kt_window * 1e9),
                                                int(issues[-1]), network=network,
                                                transposition=transposition,
                                                sensors=(shared or {}).get("sensors"))
    fn = get_method(method)
    clouds: dict[int, CloudObservation] = {}
    notes: dict[str, str] = {}
    heights = np.full(issues.size, np.nan)
    motion_choice = np.zeros(issues.size, np.int64)
    no_height: list[int] = []
    cam_attrs: dict[str, str] = {}
    cam_assisted: tuple[str, ...] = ()
    if method == "raytrace":
        inst = arc.instrument_config(site, instrument)
        pos = tuple(float(x) for x in (inst.position_enu_m if inst is not None else (0, 0, 0)))
        cam = camera_for(arc, site, instrument, camera,
                         at=pd.Timestamp(int(issues[0]), tz="UTC"))
        model, cam_assisted = cam.model, cam.truth_assisted
        # mapped with truth (a true camera, a calibration seeded from truth): the inputs made
        # through truth (*_truth products) are taken where there are any, and say so
        tr = bool(cam_assisted)
        hs = memo(("height", height, height_m, tr),
                  lambda: fi.HeightSource(arc, site, height, height_m=height_m, truth=tr))
        ms = memo(("motion", instrument, tr),
                  lambda: fi.MotionSource(arc, site, instrument, truth=tr))
        cls_name = memo(("class_product", instrument, classes, tr),
                        lambda: fi.class_product(arc, site, instrument, classes, truth=tr))
        rasters = memo(("rasters", instrument, classes, tr),  # opened once
                       lambda: fi.ClassRasters(arc, site, instrument, classes, truth=tr))
        cls_assisted = memo(("class_assisted", cls_name),
                            lambda: fi.product_truth_assisted(arc, site, cls_name)) \
            if classes == "product" else ()
        cam_assisted = tuple(sorted(set(cam_assisted) | set(hs.truth_assisted)
                                    | set(ms.truth_assisted) | set(cls_assisted)))
        maps_cache: dict[tuple[int, float], np.ndarray] = {}
        ftimes = memo(("frame_times", instrument, classes, tr),
                      lambda: fi.frame_times(arc, site, instrument, classes, truth=tr)) \
            if steer_lag_s else None
        chooser = VelocityChooser()
        # the measured point targets: the checks of the candidate motions
        pt_rows = np.array([k for k, kind in enumerate(targets.kinds)
                            if kind == "point" and np.isfinite(kt[:, k]).any()], np.int64)
        pt_pos = np.stack([targets.points_enu_m[targets.index == k][0] for k in pt_rows]) \
            if pt_rows.size else np.zeros((0, 3))
        from skycast.forecast.baselines import carried_kt
        from skycast.forecast.interface import sun_at

        kt_issue = carried_kt("persistence", t_hist, kt, issues)
        z_is, a_is = sun_at(issues, cs)
        notes["camera"] = cam.source
        cam_attrs = {"camera_note": cam.note, "calibration_id": cam.calibration_id}
        mj = model.to_json()
        for i, t in enumerate(issues):
            hh, hsrc = hs.at(int(t))
            heights[i] = hh
            notes["height"] = hsrc
            if not (np.isfinite(hh) and hh - pos[2] > 50.0):
                no_height.append(i)  # no cloud map: flags no_image and no_height
                continue
            proj = fi.projector(mj, round(float(hh - pos[2]), 0), pos, map_px, MAX_ZENITH_DEG)
            cls = rasters.at(int(t))
            if cls.shape != (model.image_size[1], model.image_size[0]):
                raise BadInputError(f"{archive}:{site}/{instrument}", f"classes of shape "
                                    f"{cls.shape} for a camera model of "
                                    f"{model.image_size[::-1]}")
            cmap = cloud_map_from_classes(cls, proj)
            key = round(float(hh - pos[2]), 0)
            maps_cache[(int(t), key)] = cmap
            vel = ms.at(int(t), hh - pos[2])
            if steer_lag_s and pt_rows.size:
                cands = ordered_candidates(vel, ms.candidates_at(int(t), hh - pos[2])[1:])
                j = np.searchsorted(ftimes, int(t) - int(steer_lag_s * 1e9), side="right") - 1
                if j >= 0 and int(t) - ftimes[j] >= 30e9 and np.isfinite(cands[2]).all():
                    te = int(ftimes[j])
                    if (te, key) not in maps_cache:
                        maps_cache[(te, key)] = cloud_map_from_classes(rasters.at(te), proj)
                    chooser.update(maps_cache[(te, key)], (t - te) / 1e9, cands,
                                   grid=proj.grid, layer_height_m=float(hh),
                                   points_enu_m=pt_pos, sun_zenith_deg=float(z_is[i]),
                                   sun_azimuth_deg=float(a_is[i]),
                                   kt_measured=kt_issue[i, pt_rows])
                k_best = chooser.choose()
                if k_best > 0 and np.isfinite(cands[k_best]).all():
                    vel = cands[k_best]
                    motion_choice[i] = k_best
            clouds[int(t)] = CloudObservation(pd.Timestamp(int(t), tz="UTC"), cmap, proj.grid,
                                              float(hh), vel, cloud_fraction(cls)["total"])
        notes["motion"] = f"{ms.name} ({ms.method}, mapped at {ms.height_m:g} m)"
        if steer_lag_s:
            notes["motion"] += ("; per issue the pooled motion or a resolved layer's, whichever "
                                f"verified best (the image {steer_lag_s:g} s before advected to "
                                "the issue, against the clear-sky index measured then)")
    assisted = sorted(set(truth_assisted(camera=camera, classes=classes, height=height))
                      | set(cam_assisted))
    inputs = ForecastInputs(issues, t_hist, kt, clouds)
    snaps = list(range(0, issues.size, snapshot_every)) if (shadow_maps and snapshot_every) \
        else []
    opts = {"step_s": step_s, "shadow_grid": grid if shadow_maps else None,
            "snapshot_issues": snaps, **(method_options or {})} if method == "raytrace" else {}
    fc = fn(inputs, targets, h, clear_sky=cs, **opts)
    if no_height:
        fc.flags[np.asarray(no_height)] |= 16
    bl = {b: get_method(b)(inputs, targets, h, clear_sky=cs) for b in baselines}
    ds = forecast_dataset(fc, inputs, targets, h, clear_sky=cs, kt_basis=basis, baselines=bl,
                          transposition=transposition,
                          shadow_grid=grid if shadow_maps else None,
                          attrs={"measurement_sources": json.dumps(sources),
                                 **{f"{k}_source": v for k, v in notes.items()},
                                 **cam_attrs,
                                 **truth_attrs(assisted)})
    ds["motion_choice"] = ("issue_time", motion_choice,
                           {"units": "1", "long_name": "motion advected: 0 pooled, 1 the slower "
                            "resolved layer, 2 the faster (skycast.forecast.steering)"})
    # measured clear-sky index at issue (persistence's own input), for the evaluation
    ds["kt_measured_at_issue"] = (("issue_time", "target"), fc.fill_kt.astype(np.float32),
                                  {"units": "1", "long_name": "measured clear-sky index of the "
                                   "last 60 s before issue (pooled where unmeasured)"})
    if in_memory:
        path = None
    else:
        Path(scratch_dir).mkdir(parents=True, exist_ok=True)
        path = str(Path(scratch_dir) / f"block-{issues[0]}.zarr")
        ds.to_zarr(path, mode="w", zarr_format=3, consolidated=False)
    return {"path": path, **({"dataset": ds} if in_memory else {}), "n_issues": int(issues.size),
            "flags": {str(k): int(((fc.flags & k) > 0).sum()) for k in ISSUE_FLAGS},
            "notes": notes,
            "truth_assisted": assisted}


class _Memo:
    """``memo(key, make)``: ``shared[key]``, made once (no ``shared``: made every call)."""

    def __init__(self, shared: dict | None) -> None:
        self.shared = shared

    def __call__(self, key, make):
        if self.shared is None:
            return make()
        if key not in self.shared:
            self.shared[key] = make()
        return self.shared[key]


def load_sensor_span(archive: str, site: str, blocks: list[list[str]], *,
                     network: str | None = None, kt_window_s: float = 7200.0) -> dict:
    """The sensor networks' records over every block's measurement window (``kt_window_s``
    before a block's first issue to its last), read once, in memory, for
    :func:`skycast.tasks.forecast_inputs.measured_kt` to slice per block."""
    arc = Archive(archive, "r")
    first = int(pd.Timestamp(blocks[0][0]).value) - int(kt_window_s * 1e9)
    last = int(pd.Timestamp(blocks[-1][-1]).value)
    nets = arc.networks(site)
    if network is not None:
        nets = [n for n in nets if n == network]
    t0, t1 = np.datetime64(first, "ns"), np.datetime64(last, "ns")
    return {net: arc.sensors(site, net).sel(time=slice(t0, t1)).load() for net in nets}


def merge_stored_issues(arc: Archive, site: str, name: str, ds):
    """``ds`` with the stored product's issue times outside ``ds``'s span (the other days of a
    nightly run), in time order: a day's forecast replaces its own span only. Returns ``(ds,
    number of stored issues kept)``; a stored cube of other horizons, targets or variables
    (made with other options) cannot be merged and is replaced (``None`` kept)."""
    try:
        old = arc.product(site, name)
    except KeyError:
        return ds, 0
    it = old["issue_time"].values
    keep = (it < ds["issue_time"].values[0]) | (it > ds["issue_time"].values[-1])
    if not keep.any():
        return ds, 0
    same = (set(old.data_vars) == set(ds.data_vars) and set(old.dims) == set(ds.dims)
            and "snapshot" not in ds.dims
            and np.array_equal(old["horizon"].values, ds["horizon"].values)
            and [str(t) for t in old["target"].values] == [str(t) for t in ds["target"].values])
    if not same:
        return ds, None
    old = old.isel(issue_time=np.flatnonzero(keep)).load()
    new = ds.load()
    return concat_rows(old, new, "issue_time"), int(keep.sum())


def finish_forecast(archive: str, site: str, instrument: str, blocks: list[dict], *,
                    provenance: dict, remove_scratch: bool = True,
                    keep_other_issues: bool = False) -> dict:
    """Concatenate the blocks in time order, write ``forecast/<instrument>``, summarise.

    ``keep_other_issues`` (the nightly run's days): the stored product's issue times outside
    this run's span stay in it (:func:`merge_stored_issues`); otherwise the product is this
    run's cube only."""
    import xarray as xr

    if not blocks:
        raise BadInputError(f"{archive}:{site}/{instrument}", "no forecast blocks to write")
    paths = sorted({b["path"] for b in blocks if b.get("path")})
    # blocks held in memory (run_forecast_local) and blocks in scratch stores, in time order
    parts = sorted([b["dataset"] for b in blocks if b.get("dataset") is not None]
                   + [xr.open_zarr(p, consolidated=False) for p in paths],
                   key=lambda d: d["issue_time"].values[0])
    ds = xr.concat(parts, dim="issue_time", data_vars="minimal", coords="minimal",
                   compat="override", join="override",
                   combine_attrs="drop_conflicts") if len(parts) > 1 else parts[0]
    if "shadow_map" in ds and len(parts) > 1:
        ds = ds.drop_vars([v for v in ("shadow_map", "snapshot_time") if v in ds])
        maps = [p[["shadow_map"]] for p in parts if "shadow_map" in p]
        ds = ds.merge(xr.concat(maps, dim="snapshot")) if maps else ds
    ds = ds.sortby("issue_time")
    it = ds["issue_time"].values
    if np.any(np.diff(it.astype("int64")) <= 0):
        raise BadInputError(f"{archive}:{site}/{instrument}", "duplicate issue times across "
                            "forecast blocks")
    ds["issue_time"].attrs["timezone"] = "UTC"
    ds = add_blend(ds)
    arc = Archive(archive, "a")
    assisted = sorted({k for b in blocks for k in b.get("truth_assisted", [])})
    name = product_name(instrument, assisted)
    n_day = int(ds.sizes["issue_time"])
    kept = 0
    if keep_other_issues:
        ds, kept = merge_stored_issues(arc, site, name, ds)
    arc.write_product(site, name, ds, provenance={
        **provenance, "instrument": instrument,
        **({"truth_assisted": assisted} if assisted else {})})
    from skycast.forecast.raytrace import ISSUE_FLAGS

    flags = {k: sum(b["flags"].get(k, 0) for b in blocks) for k in map(str, ISSUE_FLAGS)}
    for p in parts:
        p.close()
    if remove_scratch:
        for p in paths:
            shutil.rmtree(p, ignore_errors=True)

    return {"product": name, "n_issues": n_day,
            **({"stored_issues_kept": kept} if keep_other_issues else {}),
            "n_horizons": int(ds.sizes["horizon"]), "n_targets": int(ds.sizes["target"]),
            "first_issue": pd.Timestamp(it[0]).isoformat() + "Z",
            "last_issue": pd.Timestamp(it[-1]).isoformat() + "Z",
            "issues_flagged": {ISSUE_FLAGS[int(k)]: v for k, v in flags.items()},
            "method": ds.attrs.get("method"), "notes": blocks[0].get("notes", {}),
            **({"truth_assisted": assisted} if assisted else {})}


def add_blend(ds):
    """``kt_blend``, ``ghi_blend`` and the blend weights of the image forecast with the
    statistics-only predictors (:func:`skycast.forecast.combine.blend_archive_kt`), where the
    cube holds the image forecast, persistence and the two-hour mean."""
    from skycast.forecast.combine import blend_archive_kt

    need = ("kt", "kt_persistence", "kt_window_mean_kt", "kt_measured_at_issue", "ghi_clear")
    if not all(v in ds for v in need) or ds.attrs.get("method") != "raytrace":
        return ds
    dims3 = ("issue_time", "horizon", "target")
    dt = ds["kt"].dtype
    kb, w = blend_archive_kt(
        ds["kt"].transpose(*dims3).values, ds["kt_persistence"].transpose(*dims3).values,
        ds["kt_window_mean_kt"].transpose(*dims3).values,
        ds["kt_measured_at_issue"].transpose("issue_time", "target").values,
        ds["issue_time"].values.astype("datetime64[ns]").astype(np.int64),
        ds["horizon_s"].values, ds["ghi_clear"].transpose("issue_time", "horizon").values)
    gc = ds["ghi_clear"].transpose("issue_time", "horizon").values[..., None]
    if "kt_basis" in ds.coords:  # a plant measured by its power: its kt is not GHI's
        gc = np.where(np.asarray(ds["kt_basis"].values) == "ghi", gc, np.nan)
    note = ("blend of the image forecast (kt) with persistence and the two-hour mean kt, "
            "weights fitted on the earlier forecasts verified by each issue "
            "(skycast.forecast.combine)")
    return ds.assign(
        kt_blend=(dims3, kb.astype(dt), {"units": "1", "long_name": note}),
        ghi_blend=(dims3, (kb * gc).astype(dt), {"units": "W m-2", "long_name": "GHI of the "
                   "blend (kt_blend times the clear-sky GHI; GHI targets only)",
                   "standard_name": "surface_downwelling_shortwave_flux_in_air"}),
        blend_weight_images=(("issue_time", "horizon"), w[..., 1].astype(dt),
                             {"units": "1", "long_name": "blend weight of the image forecast"}),
        blend_weight_2h_mean=(("issue_time", "horizon"), w[..., 0].astype(dt),
                              {"units": "1", "long_name": "blend weight of the two-hour mean "
                               "kt"}))


forecast_block_task = task(forecast_block, name="forecast-block", retries=1)
finish_forecast_task = task(finish_forecast, name="forecast-finish")
