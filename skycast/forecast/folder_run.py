"""The folder forecast from per-image records and a measured GHI series (steps 3-4 of
``skycast forecast-folder``; the images are read and classified by the caller through the
per-image step :func:`skycast.detect.frame.detect_frame`).

:func:`forecast_folder_series` takes, per image, the class map on the cloud layer and the pair
motion (time order), and the measured GHI, and returns per issue and horizon three forecasts:

- ``ghi_images``: the image forecast. The latest image at or before the issue (within
  ``max_image_age_s``) is advected with the motion filtered in time order (eq. 4.2,
  :class:`skycast.motion.filter.CMVFilter`, past images only) and ray traced along the sun's
  line of sight at every valid time (eq. 6.2) over a footprint disc
  (:func:`skycast.forecast.folder.footprint_targets`); the class fractions become a clear-sky
  index with the kt modes of the last two hours (section 6.4), unseen sky filled by
  :func:`skycast.forecast.fill.unknown_fill_kt`.
- ``ghi_statistics``: the statistics-only predictor, from the measurements alone: smart
  persistence relaxed toward the two-hour mean by the measured autocorrelation at the horizon
  (:mod:`skycast.forecast.fill`).
- ``ghi``: the blend of smart persistence, the two-hour mean and the image forecast with weights
  fitted on the issuer's own earlier, already verified forecasts
  (:func:`skycast.forecast.folder.blend_weights`), the final forecast.

GHI is the clear-sky index times the clear-sky GHI (pvlib Ineichen); below 20 W m-2 of clear
sky the last measured GHI is carried (clipped to the clear sky); with no kt history at all the
clear sky. Nothing measured after an issue enters its forecasts (tests/skycast/forecast/
test_no_peeking.py). :func:`score_folder_forecast` verifies the forecasts in sample through
:func:`skycast.verify.accumulate.verify_arrays`.

References
----------
Urquhart, B. (2014), eq. 4.2 (the motion filter), eqs. 6.1-6.2 and sections 6.2-6.4 (the ray
trace, the unseen sky and the kt modes), section 6.5.2.1 (verification, sun zenith < 80 deg).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.forecast.baselines import MIN_CLEAR_SKY_WM2
from skycast.times import to_utc

__all__ = ["FolderFrame", "FolderForecast", "folder_frame", "forecast_folder_series",
           "score_folder_forecast", "LOW_CLEAR_SKY_WM2"]

LOW_CLEAR_SKY_WM2 = MIN_CLEAR_SKY_WM2
"""Below this clear-sky GHI [W m-2] the last measured GHI is carried (kt undefined:
:data:`skycast.forecast.baselines.MIN_CLEAR_SKY_WM2`, the clear-sky index's one guard)."""


@dataclass(frozen=True)
class FolderFrame:
    """One image of the folder: its state and, when ``state == "ok"``, its class map on the
    cloud layer (uint8, 255 unknown), cloud fraction and the motion of the pair it ends
    (NaN: none) [m s-1, east and north]."""

    time_s: float
    state: str  # "ok", "night" or "unreadable"
    cloud_map: np.ndarray | None = None
    cloud_fraction: float = float("nan")
    u_ms: float = float("nan")
    v_ms: float = float("nan")
    n_vectors: int = 0


def folder_frame(rgb: np.ndarray | None, time_s: float, *, sky: np.ndarray,
                 sun_px_per_deg: float, projector, previous: tuple[float, np.ndarray] | None,
                 motion_fn, max_pair_dt_s: float
                 ) -> tuple[FolderFrame, tuple[float, np.ndarray] | None]:
    """The record of one folder image (step 3) and what the next image pairs with.

    The image (8-bit display RGB; None: unreadable or of another size) goes through the
    per-image step :func:`skycast.detect.frame.detect_frame` on the folder's ``sky`` with the
    sun found in the image and the night test (:data:`skycast.detect.frame.NIGHT_LEVEL`), its
    classes and red-blue ratio mapped by ``projector``; when ``previous`` (time, ratio map of
    the image before) is at most ``max_pair_dt_s`` older, ``motion_fn`` (a registered motion
    method, :func:`skycast.motion.interface.get_method`) gives the pair's motion. Returns the
    :class:`FolderFrame` and ``(time_s, ratio map)`` for the next image (None after an image
    that cannot pair: unreadable or night).
    """
    from skycast.detect.frame import NIGHT_LEVEL, detect_frame

    if rgb is None:
        return FolderFrame(float(time_s), "unreadable"), None
    fr = detect_frame(rgb, encoding="display", sky=sky, sun_px_per_deg=sun_px_per_deg,
                      night_level=NIGHT_LEVEL, projector=projector)
    if fr.night:
        return FolderFrame(float(time_s), "night"), None
    u = v = float("nan")
    n = 0
    if previous is not None and 0 < time_s - previous[0] <= max_pair_dt_s:
        est = motion_fn(previous[1], fr.ratio_map, time_s - previous[0],
                        spacing_m=projector.grid.spacing_m)
        u, v, n = float(est.u_ms), float(est.v_ms), int(est.n_vectors)
    return (FolderFrame(float(time_s), "ok", fr.cloud_map, fr.total_cloud_fraction, u, v, n),
            (float(time_s), fr.ratio_map))


@dataclass
class FolderForecast:
    """Forecasts per issue (p) and horizon (q) (module docstring); GHI [W m-2], kt [-]."""

    issue_ns: np.ndarray
    horizons_s: np.ndarray
    valid_ns: np.ndarray
    ghi: np.ndarray
    ghi_images: np.ndarray
    ghi_statistics: np.ndarray
    ghi_smart_persistence: np.ndarray
    ghi_mean_2h: np.ndarray
    ghi_clear: np.ndarray
    sun_zenith_deg: np.ndarray
    weights: np.ndarray  # (p, q, 2): [a_2h, a_img]
    fallbacks: dict[str, int] = field(default_factory=dict)
    issues_without_kt_history: int = 0
    transmissivities: np.ndarray | None = None  # (p, q, 3): clear, thin, thick kt used


def _issue_times(meas_ns: np.ndarray, t0_ns: int, t1_ns: int, every_min: float) -> np.ndarray:
    """Measurement times inside the image sequence, at most one per ``every_min``."""
    cand = meas_ns[(meas_ns >= t0_ns) & (meas_ns <= t1_ns)]
    issues, last = [], None
    for x in cand:
        if last is None or x - last >= every_min * 60e9 - 1:
            issues.append(int(x))
            last = x
    return np.asarray(issues, np.int64)


def _filtered_motion(frames: list[FolderFrame]) -> dict[float, tuple[float, float]]:
    """The eq. 4.2 filter over the frames in time order (past only)."""
    from skycast.motion.filter import CMVFilter

    filt = CMVFilter()
    vel = {}
    for r in frames:
        if r.state != "ok":
            continue
        if np.isfinite(r.u_ms):
            uf, vf, _ = filt.update(r.time_s, r.u_ms, r.v_ms, n_raw=max(r.n_vectors, 4),
                                    cloud_fraction=np.nan_to_num(r.cloud_fraction))
        else:
            uf = vf = np.nan
        vel[r.time_s] = (uf, vf)
    return vel


def forecast_folder_series(frames: list[FolderFrame], meas_time_ns, meas_ghi_wm2, *,
                           latitude: float, longitude: float, altitude_m: float, grid,
                           height_m: float, horizons_min, issue_every_min: float = 1.0,
                           max_image_age_s: float = 120.0,
                           meas_cadence_s: float = float("nan"),
                           source: str = "measurements",
                           learn_transmissivities: bool = False) -> FolderForecast:
    """The folder forecast (module docstring).

    Parameters
    ----------
    frames : list of FolderFrame
        The images in time order.
    meas_time_ns, meas_ghi_wm2 : array_like (n,)
        Measured GHI [W m-2] at increasing UTC times [ns].
    latitude, longitude, altitude_m : float
        The site [deg, deg, m].
    grid : skycast.motion.cloudmap.CloudMapGrid
        The grid of the frames' cloud maps.
    height_m : float
        Cloud layer height above the camera [m].
    horizons_min : sequence of float
        Horizons [min].
    issue_every_min : float
        At most one issue per this many minutes (at measurement times inside the images).
    max_image_age_s : float
        Older latest images count as no image.
    meas_cadence_s : float
        Cadence of the measurements [s] (NaN: 60 s).
    source : str
        Names the measurements in errors.
    learn_transmissivities : bool
        Fit the clear / thin / thick clear-sky indices on the issuer's own verified forecasts
        (:func:`skycast.forecast.folder.learned_transmissivities`); default the kt modes alone
        (section 6.4), which scored better on the held-out twin day (docs/FORECAST.md).
    """
    from skycast.camera.solar import sun_position
    from skycast.forecast.baselines import ClearSky, carried_kt, clear_sky_index
    from skycast.forecast.fill import lag_autocorrelation, unknown_fill_kt
    from skycast.forecast.folder import (
        blend,
        blend_prior,
        blend_weights,
        footprint_radius_m,
        footprint_targets,
        learned_transmissivities,
    )
    from skycast.forecast.irradiance import kt_from_fractions, transmissivities
    from skycast.forecast.kt_modes import kt_modes_at
    from skycast.forecast.raytrace import CloudObservation, raytrace_fractions

    m_t = np.asarray(meas_time_ns, np.int64)
    m_ghi = np.asarray(meas_ghi_wm2, float)
    hz = [float(h) for h in horizons_min]
    t_img = np.array([f.time_s for f in frames])
    if t_img.size == 0:
        raise BadInputError("images", "no image to forecast from")
    t0_ns, t1_ns = int(t_img[0] * 1e9), int(t_img[-1] * 1e9)
    issues = _issue_times(m_t, t0_ns, t1_ns, issue_every_min)
    if not issues.size:
        raise BadInputError(source, "no measurement time inside the image sequence "
                            f"({pd.Timestamp(t0_ns, tz='UTC').isoformat()} to "
                            f"{pd.Timestamp(t1_ns, tz='UTC').isoformat()})")
    by_time = {f.time_s: f for f in frames}
    vel = _filtered_motion(frames)
    ok_t = np.array([f.time_s for f in frames if f.state == "ok"])
    cs = ClearSky(latitude, longitude, altitude_m)
    hs = np.asarray(hz) * 60.0
    q = hs.size
    valid = issues[:, None] + np.rint(hs * 1e9).astype(np.int64)[None, :]
    kt_m = clear_sky_index(m_ghi, cs.ghi(m_t.astype("datetime64[ns]")))
    mcad = meas_cadence_s if np.isfinite(meas_cadence_s) else 60.0
    k_sp = carried_kt("smart_persistence", m_t, kt_m, issues, max_age_s=max(60.0, 2.0 * mcad))
    k_2h = carried_kt("window_mean_kt", m_t, kt_m, issues)
    modes = kt_modes_at(m_t.astype("datetime64[ns]"), kt_m, issues.astype("datetime64[ns]"))
    vz, vaz = sun_position(to_utc(valid.ravel(), source="valid times", timezone="UTC"), latitude,
                           longitude, altitude_m)
    vz, vaz = vz.reshape(valid.shape), vaz.reshape(valid.shape)
    ghi_clr_v = cs.ghi(valid.ravel().astype("datetime64[ns]")).reshape(valid.shape)
    fr_all = np.full((issues.size, q, 4), np.nan)
    r_fill = lag_autocorrelation(m_t, kt_m, issues, hs)
    ksp2 = np.where(np.isfinite(k_sp), k_sp, k_2h)
    fill_h = unknown_fill_kt("blend", ksp2[:, None], k_2h[:, None], r_fill)  # (p, q, 1)
    fallback = {"night_or_low_sun": 0, "no_image": 0, "no_motion": 0,
                "no_measurement_history": 0}
    for i, t in enumerate(issues):
        ts = t / 1e9
        j = np.searchsorted(ok_t, ts, side="right") - 1
        if not np.isfinite(k_sp[i]):
            fallback["no_measurement_history"] += 1
        if (vz[i] >= 85.0).all():
            fallback["night_or_low_sun"] += 1
            continue
        if j < 0 or ts - ok_t[j] > max_image_age_s:
            fallback["no_image"] += 1
            continue
        rec = by_time[ok_t[j]]
        u, v = vel.get(ok_t[j], (np.nan, np.nan))
        if not np.isfinite(u):
            fallback["no_motion"] += 1
        lag = ts - ok_t[j]
        speed = float(np.hypot(u, v)) if np.isfinite(u) else 0.0
        tg = footprint_targets(footprint_radius_m(hs + lag, speed, height_m))
        obs = CloudObservation(pd.Timestamp(int(ok_t[j] * 1e9), tz="UTC"), rec.cloud_map, grid,
                               height_m, np.array([u, v]), rec.cloud_fraction)
        sh = raytrace_fractions(obs, tg, hs + lag, vz[i], vaz[i])
        fr_all[i] = sh.fractions[np.arange(q), np.arange(q)]  # horizon k on its own disc
    # observed kt at the valid times (exact series times; nearest within half a cadence), and
    # when each was measured: a forecast counts as verified from then on
    pos = np.clip(np.searchsorted(m_t, valid), 0, m_t.size - 1)
    pos2 = np.clip(pos - 1, 0, m_t.size - 1)
    near = np.where(np.abs(m_t[pos] - valid) <= np.abs(m_t[pos2] - valid), pos, pos2)
    close = np.abs(m_t[near] - valid) <= max(1e9, 0.5 * mcad * 1e9)
    obs_kt = np.where(close, kt_m[near], np.nan)
    known_ns = np.where(close, m_t[near], np.iinfo(np.int64).max)
    prior_tr = np.array([tuple(transmissivities(m)) for m in modes], float).reshape(-1, 3)
    if learn_transmissivities:
        trans = learned_transmissivities(fr_all, fill_h[..., 0], obs_kt, issues, known_ns,
                                         prior_tr, ghi_clr_v ** 2)
    else:
        trans = np.broadcast_to(prior_tr[:, None, :], (issues.size, q, 3)).copy()
    x_img = kt_from_fractions(fr_all[:, :, None, :], trans, fill_h)[..., 0]
    comps = np.stack([np.broadcast_to(ksp2[:, None], (issues.size, q)),
                      np.broadcast_to(k_2h[:, None], (issues.size, q)), x_img], axis=-1)
    w = blend_weights(comps, obs_kt, issues, known_ns, ghi_clr_v ** 2,
                      prior=blend_prior(r_fill))
    last_ghi = np.interp(issues, m_t, m_ghi)  # only used below 20 W m-2 of clear sky
    low = ghi_clr_v < LOW_CLEAR_SKY_WM2

    def to_ghi(kt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g = np.where(np.isfinite(kt), kt * ghi_clr_v, np.nan)
        g = np.where(low, np.minimum(np.maximum(last_ghi[:, None], 0.0), ghi_clr_v), g)
        none = ~np.isfinite(g)
        return np.where(none, ghi_clr_v, g), none  # nothing measured for two hours: clear sky

    ghi, no_kt = to_ghi(blend(comps, w))
    ghi_stats, _ = to_ghi(fill_h[..., 0])
    return FolderForecast(issues, hs, valid, ghi, x_img * ghi_clr_v, ghi_stats,
                          ksp2[:, None] * ghi_clr_v, k_2h[:, None] * ghi_clr_v, ghi_clr_v, vz, w,
                          fallback, int(no_kt.any(axis=1).sum()), trans)


def score_folder_forecast(fc: FolderForecast, meas_time_ns, meas_ghi_wm2, *,
                          max_zenith_deg: float = 80.0) -> dict:
    """In-sample scores against the given series through
    :func:`skycast.verify.accumulate.verify_arrays`: RMSE and MAE [W m-2] of the forecast, the
    images alone (smart persistence where they say nothing), smart persistence and the
    two-hour mean kt, and skill = 1 - RMSE / RMSE_baseline, on the samples whose valid time is
    a series time, the sun below ``max_zenith_deg`` and every compared forecast finite."""
    from skycast.verify.accumulate import records, verify_arrays

    m_t = np.asarray(meas_time_ns, np.int64)
    m_ghi = np.asarray(meas_ghi_wm2, float)
    valid = fc.valid_ns
    pos = np.clip(np.searchsorted(m_t, valid), 0, m_t.size - 1)
    obs = np.where(m_t[pos] == valid, m_ghi[pos], np.nan)
    images = np.where(np.isfinite(fc.ghi_images), fc.ghi_images, fc.ghi_smart_persistence)
    series = {"forecast": fc.ghi, "images_only": images,
              "smart_persistence": fc.ghi_smart_persistence, "mean_kt_2h": fc.ghi_mean_2h}
    sel = np.isfinite(obs) & np.isfinite(fc.ghi) & np.isfinite(fc.ghi_smart_persistence) \
        & np.isfinite(fc.ghi_mean_2h)
    o = np.where(sel, obs, np.nan)
    h = np.broadcast_to(fc.horizons_s[None, :], valid.shape)
    zen = fc.sun_zenith_deg
    rows = [{"horizon_min": float(x) / 60.0} for x in fc.horizons_s]
    for name in ("forecast", "images_only"):
        for b in ("smart_persistence", "mean_kt_2h"):
            res = records(verify_arrays(horizon_s=h, forecast=series[name], observed=o,
                                        reference=series[b], metrics=("errors",),
                                        zenith_deg=zen, max_zenith_deg=max_zenith_deg))
            for row, r in zip(rows, res, strict=True):
                row["n"] = int(r["n"])
                row[f"rmse_{name}"], row[f"mae_{name}"] = r["rmse"], r["mae"]
                row[f"rmse_{b}"], row[f"mae_{b}"] = r["reference_rmse"], r["reference_mae"]
                row[f"skill_{name}_vs_{b}"] = r["skill"]
    order = ["horizon_min", "n"] + [f"{m}_{s}" for s in series for m in ("rmse", "mae")] + \
        [f"skill_{n}_vs_{b}" for b in ("smart_persistence", "mean_kt_2h")
         for n in ("forecast", "images_only")]
    return {"note": "in-sample: against the measurement file given (every forecast whose "
                    "valid time is one of its times, sun zenith < 80 deg)",
            "horizons": [{k: row[k] for k in order} for row in rows]}
