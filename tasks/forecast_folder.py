"""``skycast forecast-folder``: GHI forecasts at the camera from a folder of sky images and a
measured GHI series, with only past data at each issue (science in
:mod:`skycast.forecast.folder`).

1. The images (``skycast.storage.image_folder``: whole-name strptime pattern, read in
   ``timezone``: ``--timezone``, else the site's ``camera_timezone``, else UTC) are decoded
   at a reduced size; the sky circle and rim obstructions come from a median of daytime images
   (``skycast.motion.folder.estimate_geometry``).
2. The sun is found in up to 300 daytime images spread over the folder
   (``skycast.detect.sky_region.find_sun_mask``) and the camera model is fitted to the sun's
   true directions at those times (chapter 3), or the fallback of
   :func:`skycast.forecast.folder.fit_sun_geometry` is used and reported. The camera geometry is
   fitted from the whole folder; everything else uses only data at or before each issue.
3. Each image is classified (the detection stage's default method, sun disc and glare left
   out), mapped onto the cloud layer (eq. 6.1) at ``--cloud-height-m`` (else an assumed
   1,500 m, which cancels at the camera), and consecutive images within 1.5 cadences give the
   motion (the motion stage's default method on the red-blue ratio maps), filtered in time
   order by eq. 4.2.
4. Issues: every measurement time inside the image sequence, at most one per
   ``issue_every_min``. At each issue the latest image at or before it (within
   ``max_image_age_s``) is advected and ray traced along the sun's line of sight at every valid
   time (eq. 6.2) over a footprint disc; the class fractions become a clear-sky index with the
   kt modes of the last two hours of measurements (section 6.4); this image forecast is blended
   with smart persistence and the two-hour mean kt by weights fitted on the issuer's own earlier,
   already verified forecasts. GHI is that index times the clear-sky GHI (pvlib Ineichen).

Night, a sun too low to trace, no image, no motion and no measurement history are handled as
persistence-like fallbacks and counted in the output.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.storage.image_folder import list_timed_images, read_rgb
from skycast.times import from_ns, iso_z, to_utc

__all__ = ["run_forecast_folder", "TABLE_COLUMNS"]

TABLE_COLUMNS = ("time_utc", "horizon_s", "forecast", "observed", "reference", "issue_time_utc",
                 "forecast_images", "forecast_statistics", "sun_zenith_deg")
"""Columns of the folder forecast's table (one row per issue and horizon, ``--csv``): the
valid time, the horizon [s], the forecast GHI, the measured GHI at the valid time (empty when
not measured), smart persistence (the reference), the issue time, the image-only forecast, the
statistics-only predictor (smart persistence relaxed toward the two-hour mean kt by the
measured autocorrelation) [all W m-2] and the sun zenith at the valid time [deg]. The first five
are the ``skycast evaluate-table`` contract; it ignores the others."""

_GEOM = None
_PROJ = None


def _init(geom, proj) -> None:
    from skycast.tasks.threads import single_threaded

    global _GEOM, _PROJ
    single_threaded()
    _GEOM, _PROJ = geom, proj


def _read(path: str, max_side_px: int) -> np.ndarray | None:
    """One image at the work size, None when unreadable or of another size."""
    rgb = read_rgb(path, max_side_px=max_side_px)
    return None if rgb is None or rgb.shape[:2] != _GEOM.shape else rgb


def _sun_chunk(paths: list[str], max_side_px: int):
    from skycast.forecast.folder import sun_in_frame

    out = []
    for p in paths:
        rgb = _read(p, max_side_px)
        out.append(None if rgb is None else sun_in_frame(rgb, _GEOM.sky,
                                                         px_per_deg=_GEOM.circle[2] / 90.0))
    return out


def _frame_chunk(items: list[tuple[str, float]], max_side_px: int, motion_method: str,
                 max_pair_dt_s: float):
    """The records of a run of frames (:func:`skycast.forecast.folder_run.folder_frame`)."""
    from skycast.forecast.folder_run import folder_frame
    from skycast.motion.interface import get_method

    fn = get_method(motion_method)
    out = []
    prev = None
    for path, t in items:
        rec, prev = folder_frame(_read(path, max_side_px), t, sky=_GEOM.sky,
                                 sun_px_per_deg=_GEOM.circle[2] / 90.0, projector=_PROJ,
                                 previous=prev, motion_fn=fn, max_pair_dt_s=max_pair_dt_s)
        out.append(rec)
    return out


def run_forecast_folder(folder: str, pattern: str, site: str, measurements: str,
                        horizons_min: list[float], *, issue_every_min: float = 1.0,
                        cloud_height_m: float | None = None, workers: int | None = None,
                        max_side_px: int = 640, map_px: int = 256,
                        max_image_age_s: float | None = None,
                        motion_method: str | None = None, timezone: str | None = None,
                        projection: str = "equisolid", rotation_deg: float | None = None,
                        mirrored: bool | None = None, class_kt: str = "modes",
                        table: bool = False, on_progress=None) -> dict:
    """The folder forecast (module docstring); returns the CLI's JSON mapping.

    ``timezone`` (an IANA name or ``UTC+08:00``) is the zone of the file-name times; None: the
    site's ``camera_timezone`` (default UTC). ``projection``, ``rotation_deg`` and ``mirrored``
    set the lens model (:func:`skycast.forecast.folder.fit_sun_geometry`). With ``table`` the
    mapping also holds ``"table"``: a DataFrame of :data:`TABLE_COLUMNS` (not JSON; the CLI
    writes it with ``--csv``). ``on_progress(stage, done, total)`` follows the image work.
    ``class_kt``: ``learned`` (the class clear-sky indices fitted on the issuer's verified
    forecasts, :func:`skycast.forecast.folder.learned_transmissivities`) or ``modes`` (the kt
    modes alone, section 6.4).
    """
    from skycast.camera.solar import sun_position
    from skycast.config import SiteConfig
    from skycast.forecast.folder import ASSUMED_HEIGHT_M, fit_sun_geometry
    from skycast.forecast.folder_run import (
        LOW_CLEAR_SKY_WM2,
        FolderFrame,
        forecast_folder_series,
        score_folder_forecast,
    )
    from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector
    from skycast.motion.folder import estimate_geometry
    from skycast.motion.interface import DEFAULT_METHOD, get_method
    from skycast.storage.configs import load_config
    from skycast.storage.measurement_csv import read_ghi_csv
    from skycast.tasks.motion_folder import _sample_daytime

    t_start = time.perf_counter()
    motion_method = motion_method or DEFAULT_METHOD
    get_method(motion_method)
    hz = sorted({float(h) for h in horizons_min})
    if not hz or hz[0] < 0 or not np.isfinite(hz).all():
        raise BadInputError("--horizons", f"horizons must be non-negative minutes, got "
                            f"{horizons_min}")
    if not issue_every_min > 0:
        raise BadInputError("--issue-every-min", f"{issue_every_min}: must be > 0")
    if class_kt not in ("learned", "modes"):
        raise BadInputError("--class-kt", f"{class_kt!r}: use learned or modes")
    if cloud_height_m is not None and not cloud_height_m > 0:
        raise BadInputError("--cloud-height-m", f"{cloud_height_m}: must be > 0")
    cfg = load_config(site, SiteConfig)
    tz = timezone or cfg.camera_timezone or "UTC"
    tz_src = ("--timezone" if timezone else "the site's camera_timezone"
              if cfg.camera_timezone and cfg.camera_timezone != "UTC" else "the default, UTC")
    meas = read_ghi_csv(measurements)
    listing = list_timed_images(folder, pattern, timezone=tz)
    imgs = listing.images
    paths = [im.path for im in imgs]
    t_img = np.array([im.time_s for im in imgs])
    inside = (meas.time_ns >= int(t_img[0] * 1e9)) & (meas.time_ns <= int(t_img[-1] * 1e9))
    if not inside.any():  # before any image work
        raise _no_overlap(measurements, imgs, meas.time_ns, tz, tz_src)
    cadence = float(np.median(np.diff(t_img))) if len(t_img) > 1 else 60.0
    max_age = float(max_image_age_s) if max_image_age_s else max(2.0 * cadence, 120.0)
    assumptions: list[str] = []
    skips: dict[str, int] = {"unmatched_names": listing.n_unmatched,
                             "duplicate_image_times": listing.n_duplicate,
                             "measurement_rows_without_ghi": meas.n_missing}
    # 1. sky region (assumed equisolid until the sun fit)
    sample = _sample_daytime(paths, max_side_px)
    if not sample:
        raise BadInputError(folder, "no readable daytime image (all night or unreadable)")
    geom0 = estimate_geometry(sample, map_px=map_px)
    n_workers = max(1, int(workers or min(2, os.cpu_count() or 1)))
    ctx = multiprocessing.get_context("spawn")
    # 2. the sun in up to 300 daytime images, then the camera model
    pick = np.unique(np.linspace(0, len(paths) - 1, min(len(paths), 300)).round().astype(int))
    sun_paths = [paths[i] for i in pick]
    step = max(1, int(np.ceil(len(sun_paths) / (4 * n_workers))))
    suns = []
    with ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init,
                             initargs=(geom0, None)) as pool:
        for part in pool.map(_sun_chunk, [sun_paths[i: i + step] for i in
                                          range(0, len(sun_paths), step)],
                             [max_side_px] * len(sun_paths)):
            suns += part
            if on_progress is not None:
                on_progress("finding the sun", len(suns), len(sun_paths))
    have = [(i, s) for i, s in zip(pick, suns, strict=True) if s is not None]
    if have:
        st = to_utc(from_ns((t_img[[i for i, _ in have]] * 1e9).astype("int64")),
                    source="image times", timezone="UTC")
        zen, az = sun_position(st, cfg.latitude, cfg.longitude, cfg.altitude_m)
        xy = np.array([s for _, s in have])
    else:
        zen = az = np.zeros(0)
        xy = np.zeros((0, 2))
    model, cal = fit_sun_geometry(geom0.circle, geom0.shape, xy, zen, az,
                                  projection=projection, rotation_deg=rotation_deg,
                                  mirrored=mirrored)
    assumptions += geom0.notes[:2] + [cal["note"]]
    height = float(cloud_height_m) if cloud_height_m else ASSUMED_HEIGHT_M
    h_src = "--cloud-height-m" if cloud_height_m else (
        f"assumed {ASSUMED_HEIGHT_M:g} m (one camera cannot measure it; for a forecast at the "
        "camera the height cancels)")
    grid = CloudMapGrid.covering(height, max_zenith_deg=75.0, n=map_px)
    proj = CloudMapProjector(model, height, grid, max_zenith_deg=75.0)
    _ = proj.pixel_coords
    # 3. classes, maps and pair motion per frame (runs overlapping by one frame)
    items = list(zip(paths, t_img.tolist(), strict=True))
    chunk = max(2, int(np.ceil(len(items) / (4 * n_workers))))
    runs = [items[max(0, i - 1): i + chunk] for i in range(0, len(items), chunk)]
    with ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init,
                             initargs=(geom0, proj)) as pool:
        parts, n_done = [], 0
        for part in pool.map(_frame_chunk, runs, [max_side_px] * len(runs),
                             [motion_method] * len(runs), [1.5 * cadence] * len(runs)):
            parts.append(part)
            n_done += len(part) - (1 if parts[:-1] else 0)
            if on_progress is not None:
                on_progress("classifying images", n_done, len(items))
    frames: dict[float, FolderFrame] = {}
    for k, part in enumerate(parts):
        for j, rec in enumerate(part):
            if k > 0 and j == 0:
                continue  # the overlap frame: its own record is in the previous run
            frames[rec.time_s] = rec
    recs = [frames[t] for t in sorted(frames)]
    skips["unreadable_images"] = sum(r.state == "unreadable" for r in recs)
    skips["night_images"] = sum(r.state == "night" for r in recs)
    # 4. the forecast itself (pure: skycast.forecast.folder_run)
    fc = forecast_folder_series(
        recs, meas.time_ns, meas.ghi, latitude=cfg.latitude,
        longitude=cfg.longitude, altitude_m=cfg.altitude_m, grid=grid, height_m=height,
        horizons_min=hz, issue_every_min=issue_every_min, max_image_age_s=max_age,
        meas_cadence_s=meas.cadence_s, source=measurements,
        learn_transmissivities=class_kt == "learned")
    issues, ghi, w, q = fc.issue_ns, fc.ghi, fc.weights, len(hz)
    fallback = fc.fallbacks
    mcad = meas.cadence_s if np.isfinite(meas.cadence_s) else 60.0
    skips["issues_without_any_kt_history"] = fc.issues_without_kt_history
    forecasts = []
    for i, t in enumerate(issues):
        iso = iso_z(int(t))
        for k in range(q):
            forecasts.append({"issue_time": iso, "horizon_min": hz[k],
                              "ghi": round(float(ghi[i, k]), 2)})
    day = ~(fc.ghi_clear < LOW_CLEAR_SKY_WM2)
    w_img = np.where(day, w[..., 1], np.nan)
    w_2h = np.where(day, w[..., 0], np.nan)
    out = {
        "horizons_min": hz,
        "forecasts": forecasts,
        "n_images": len(imgs),
        "n_issues": int(issues.size),
        "skipped": skips,
        "fallbacks": fallback,
        "fallback_rule": ("persistence-like where the images say nothing: issues without an "
                          "image, at night or with the sun below 5 deg use the blend's "
                          "measurement terms only; where the images do not verify, their blend "
                          "weight falls toward 0 (the series' own predictor: smart persistence "
                          "relaxed toward the two-hour mean by the measured autocorrelation)"),
        "blend_weight_images": [_nanmean(w_img[:, k]) for k in range(q)],
        "blend_weight_2h_mean": [_nanmean(w_2h[:, k]) for k in range(q)],
        "cloud_height_m": height, "cloud_height_source": h_src,
        "camera_geometry": {k: v for k, v in cal.items() if k != "note"},
        "sky_circle_px": [float(c) for c in geom0.circle],
        "work_image_px": [int(geom0.shape[1]), int(geom0.shape[0])],
        "motion_method": motion_method,
        "class_kt": class_kt,
        "class_kt_mean": ({k: [_nanmean(np.where(day[:, j], fc.transmissivities[:, j, c],
                                                 np.nan)) for j in range(q)]
                           for c, k in enumerate(("clear", "thin", "thick"))}
                          if fc.transmissivities is not None else None),
        "image_cadence_s": cadence, "measurement_cadence_s": mcad,
        "file_name_timezone": tz,
        "assumptions": assumptions,
        "seconds": round(time.perf_counter() - t_start, 1),
    }
    if table:
        m_t, valid = meas.time_ns, fc.valid_ns
        pos = np.clip(np.searchsorted(m_t, valid), 0, m_t.size - 1)
        pos2 = np.clip(pos - 1, 0, m_t.size - 1)
        near = np.where(np.abs(m_t[pos] - valid) <= np.abs(m_t[pos2] - valid), pos, pos2)
        close = np.abs(m_t[near] - valid) <= max(1e9, 0.5 * mcad * 1e9)
        out["table"] = pd.DataFrame({
            "time_utc": [iso_z(int(x)) for x in valid.ravel()],
            "horizon_s": np.broadcast_to(np.rint(fc.horizons_s).astype(np.int64),
                                         valid.shape).ravel(),
            "forecast": ghi.ravel(),
            "observed": np.where(close, meas.ghi[near], np.nan).ravel(),
            "reference": fc.ghi_smart_persistence.ravel(),
            "issue_time_utc": np.repeat([iso_z(int(x)) for x in issues], q),
            "forecast_images": fc.ghi_images.ravel(),
            "forecast_statistics": fc.ghi_statistics.ravel(),
            "sun_zenith_deg": fc.sun_zenith_deg.ravel(),
        }, columns=list(TABLE_COLUMNS))
    out["verification"] = score_folder_forecast(fc, meas.time_ns, meas.ghi)
    return out


def _no_overlap(measurements: str, imgs, m_t: np.ndarray, tz: str, tz_src: str
                ) -> BadInputError:
    """The error of a folder whose image times hold no measurement time, saying how the
    file-name times were read."""
    t0, t1 = (pd.Timestamp(int(imgs[k].time_s * 1e9), tz="UTC").isoformat() for k in (0, -1))
    span = (f"{pd.Timestamp(int(m_t[0]), tz='UTC').isoformat()} to "
            f"{pd.Timestamp(int(m_t[-1]), tz='UTC').isoformat()}" if m_t.size else "no rows")
    return BadInputError(measurements, f"no measurement time inside the image sequence ({t0} "
                         f"to {t1}); the file-name times were read in {tz} ({tz_src}): "
                         f"{Path(imgs[0].path).name} is {t0}; the measurements run {span}; "
                         "give the camera clock's zone with --timezone (e.g. Asia/Singapore or "
                         "UTC+08:00)")


def _nanmean(a) -> float:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else float("nan")
