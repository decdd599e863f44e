"""One twin image with its truth, and the sensor records of a time window (pure, no I/O).

:func:`render_frame` renders one camera at one instant: radiance through the true camera model,
stray light, the sensor model of its kind, and the truth raster. :func:`sensor_records` gives
station GHI, plant power and the ceilometer record for a list of times as an xarray Dataset with
dims (time, station) in the layout of the archive's sensor tables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from skycast.times import to_datetime64
from skycast.twin import irradiance as irr
from skycast.twin.render import CameraView, Trace, shadowband_mask, to_image, trace_radiance
from skycast.twin.scene import TwinScene
from skycast.twin.sensor import expose_tsi, expose_usi, fixed_pattern, vignetting
from skycast.twin.stray_light import StrayLightSpec, add_stray_light, stray_light_radiance
from skycast.twin.truth import class_raster, cloud_base_raster, cloud_contrast
from skycast.twin.world import SkyState, TwinWorld

__all__ = ["TwinFrame", "render_frame", "radiance_image", "sensor_records", "frame_rng",
           "PSF_SIGMA_PX"]

PSF_SIGMA_PX = 0.7
"""Standard deviation of the Gaussian lens point-spread function [px]."""


@dataclass
class TwinFrame:
    """A rendered image and its truth.

    Attributes
    ----------
    camera_id, kind : str
    time : pandas.Timestamp (UTC)
    raw : list of (h, w) uint16 Bayer frames (usi, shortest exposure first) or one (h, w, 3)
        uint8 JPEG-decoded image (tsi)
    exposure_times_s : tuple of float
    cloud_class : (h, w) uint8, 0/1/2/255
    cloud_base_m : (h, w) float32, lowest base on each ray [m above origin], NaN clear/not sky
    sun_xy : (x, y) [px], NaN outside the field of view
    radiance : (h, w, 3) float32 [W m-2 sr-1] or None
    """

    camera_id: str
    kind: str
    time: pd.Timestamp
    raw: list[np.ndarray] | np.ndarray
    exposure_times_s: tuple[float, ...]
    cloud_class: np.ndarray
    cloud_base_m: np.ndarray
    sun_xy: tuple[float, float]
    radiance: np.ndarray | None = None


def frame_rng(scene: TwinScene, camera_id: str, time) -> np.random.Generator:
    """Noise generator of one image, reproducible from scene seed, camera and time."""
    ns = int(pd.Timestamp(time).value // 1_000_000_000)
    return np.random.default_rng([scene.seed, ns, *camera_id.encode()])


def sun_transmission(view: CameraView, state: SkyState) -> float:
    """Direct-beam transmission from the sun to the camera through the cloud layers [1]."""
    sun_tau = irr.sun_ray_optical_depth(np.array([view.camera.position_enu_m]), state.layers,
                                        state.sun_zenith_deg, state.sun_azimuth_deg)[0]
    mu0 = max(np.cos(np.radians(state.sun_zenith_deg)), 0.02)
    return float(np.exp(-sun_tau / mu0))


def radiance_image(view: CameraView, state: SkyState, scene: TwinScene, *,
                   stray: StrayLightSpec | None = None, shade_stray: bool = False,
                   stray_out: list | None = None,
                   clear_out: list | None = None) -> tuple[np.ndarray, Trace]:
    """The radiance reaching the sensor, (h, w, 3) float32 [W m-2 sr-1], and the ray trace.

    Sky and clouds (:func:`~skycast.twin.render.trace_radiance`), stray light (the scene's
    :func:`~skycast.twin.stray_light.add_stray_light`, or the dome model ``stray`` of a
    characterisation scene; ``shade_stray`` removes it as a shade over the direct beam does),
    then the lens point-spread function (a Gaussian of :data:`PSF_SIGMA_PX`, which keeps
    demosaicing free of false colour at sharp cloud edges, as the optics of a real camera do).
    ``stray_out``, if given, receives the stray radiance added (blurred like the image).
    ``clear_out``, if given, receives the same rays without the clouds (``trace.clear_rgb``:
    clear sky, aureole, sun disc) with the same stray light and lens blur, so that the
    difference of the two images is the light of the clouds alone as each pixel records it
    (the truth's visibility rule, :func:`skycast.twin.truth.cloud_contrast`).
    """
    import cv2

    tr = trace_radiance(view, state, haze=scene.aerosol.haze)
    rgb = to_image(view, tr.rgb)
    rgb[~view.valid] = 0.0
    tau_sun = sun_transmission(view, state)
    before = rgb.copy() if clear_out is not None else None
    if stray is None:
        add_stray_light(rgb, view, state, level=scene.aerosol.stray_light,
                        sun_transmission=tau_sun)
    elif not shade_stray:
        extra = stray_light_radiance(rgb, view, state, stray, sun_transmission=tau_sun)
        rgb += extra
        if stray_out is not None:
            stray_out.append(cv2.GaussianBlur(extra, (0, 0), sigmaX=PSF_SIGMA_PX,
                                              borderType=cv2.BORDER_REFLECT))
    if clear_out is not None:
        clear = to_image(view, tr.rgb if tr.clear_rgb is None else tr.clear_rgb)
        clear[~view.valid] = 0.0
        clear += rgb - before  # the stray light of the sky as it is
        clear = cv2.GaussianBlur(clear, (0, 0), sigmaX=PSF_SIGMA_PX,
                                 borderType=cv2.BORDER_REFLECT)
        clear[~view.valid] = 0.0
        clear_out.append(clear)
    rgb = cv2.GaussianBlur(rgb, (0, 0), sigmaX=PSF_SIGMA_PX, borderType=cv2.BORDER_REFLECT)
    rgb[~view.valid] = 0.0
    return rgb, tr


def render_frame(view: CameraView, state: SkyState, scene: TwinScene, *,
                 fixed: tuple[np.ndarray, np.ndarray] | None = None,
                 keep_radiance: bool = False) -> TwinFrame:
    """Render one camera at one instant, with its truth.

    Parameters
    ----------
    view : CameraView
        From :func:`skycast.twin.render.prepare_camera`.
    state : SkyState
        From :meth:`skycast.twin.world.TwinWorld.state`.
    scene : TwinScene
    fixed : (dark, prnu), optional
        The camera's fixed pattern (:func:`~skycast.twin.render.fixed_pattern`), computed if None.
    keep_radiance : bool
        Keep the radiance image in the frame (for figures and tests).
    """
    cam = view.camera
    clear: list = []
    rgb, tr = radiance_image(view, state, scene, clear_out=clear)
    sun_xy = view.sun_pixel(state)
    rng = frame_rng(scene, cam.id, state.time)
    band = None
    if cam.kind == "usi":
        dark, prnu = fixed if fixed is not None else fixed_pattern(cam, seed=scene.seed)
        raw = expose_usi(rgb, cam, rng=rng, dark=dark, prnu=prnu)
    else:
        band = shadowband_mask(view, state.sun_azimuth_deg)
        raw = expose_tsi(rgb, cam, rng=rng, band=band, valid=view.valid,
                         vignette=vignetting(cam))
    cls = class_raster(view, tr, thin_max=scene.thin_max_optical_depth, band=band,
                       contrast=cloud_contrast(rgb, clear[0]))
    base = cloud_base_raster(view, tr, cls)
    base[(cls == 255) | (cls == 0)] = np.nan  # clear: no visible cloud, no base
    return TwinFrame(cam.id, cam.kind, state.time, raw, cam.exposure_times_s, cls, base, sun_xy,
                     rgb if keep_radiance else None)


def sensor_records(world: TwinWorld, times) -> xr.Dataset:
    """Station GHI, plant power and ceilometer cloud base at ``times`` (dims time, station).

    Variables: ``ghi`` (measured: truth plus Gaussian sensor noise, W m-2), ``ghi_true``,
    ``ghi_clear`` (pvlib Ineichen), ``kt_true``, ``power`` (plants, W), ``cloud_base_height``
    (ceilometers, m above the origin, with noise; NaN when clear). Stations, plants and
    ceilometers share the ``station`` dimension; each variable is NaN where it does not apply.
    """
    sc = world.scene
    idx = pd.DatetimeIndex(times)
    sol = world.solar_and_clearsky(idx)
    st_ids = [s.id for s in sc.stations]
    pl_ids = [p.id for p in sc.plants]
    ce_ids = [c.id for c in sc.ceilometers]
    ids = st_ids + pl_ids + ce_ids
    nt, ns = len(idx), len(ids)
    ghi_true = np.full((nt, ns), np.nan)
    ghi_clear = np.full((nt, ns), np.nan)
    kt = np.full((nt, ns), np.nan)
    power = np.full((nt, ns), np.nan)
    cbh = np.full((nt, ns), np.nan)
    pts = np.array([s.position_enu_m for s in sc.stations], dtype=float).reshape(-1, 3)
    samples = [irr.polygon_samples(p.vertices_enu_m, p.sample_spacing_m) for p in sc.plants]
    for i, t in enumerate(idx):
        state = world.state(t, solar=sol.loc[t], points=True)  # a few points: no full grid
        if len(pts):
            g = irr.ground_irradiance_arrays(pts, state)
            ghi_true[i, : len(st_ids)] = g["ghi"]
            kt[i, : len(st_ids)] = g["kt"]
            ghi_clear[i, : len(st_ids)] = state.ghi
        for j, p in enumerate(sc.plants):
            power[i, len(st_ids) + j] = irr.plant_power_w(p, state, samples=samples[j])
        for j, c in enumerate(sc.ceilometers):
            cbh[i, len(st_ids) + len(pl_ids) + j] = irr.ceilometer_base_m(c.position_enu_m,
                                                                          state.layers)
    rng = np.random.default_rng([sc.seed, 7, int(idx[0].value // 1_000_000_000) if nt else 0])
    rel = np.array([s.noise_rel for s in sc.stations] + [0.0] * (ns - len(st_ids)))
    ab = np.array([s.noise_abs_w_m2 for s in sc.stations] + [0.0] * (ns - len(st_ids)))
    ghi = ghi_true * (1 + rel * rng.standard_normal((nt, ns))) + ab * rng.standard_normal((nt, ns))
    ghi = np.where(np.isfinite(ghi_true), np.maximum(ghi, 0.0), np.nan)
    cn = np.array([0.0] * (len(st_ids) + len(pl_ids)) + [c.noise_m for c in sc.ceilometers])
    cbh = cbh + cn * rng.standard_normal((nt, ns))
    kind = ["pyranometer"] * len(st_ids) + ["pv_plant"] * len(pl_ids) + ["ceilometer"] * len(ce_ids)
    enu = np.full((ns, 3), np.nan)
    for j, s in enumerate(sc.stations):
        enu[j] = s.position_enu_m
    for j, p in enumerate(sc.plants):
        c = np.mean(np.asarray(p.vertices_enu_m), axis=0)
        enu[len(st_ids) + j] = (c[0], c[1], p.altitude_m)
    for j, c in enumerate(sc.ceilometers):
        enu[len(st_ids) + len(pl_ids) + j] = c.position_enu_m
    time = to_datetime64(idx, source="scene times")
    ds = xr.Dataset(
        {
            "ghi": (("time", "station"), ghi, {
                "units": "W m-2", "standard_name": "surface_downwelling_shortwave_flux_in_air",
                "long_name": "global horizontal irradiance (measured, with sensor noise)"}),
            "ghi_true": (("time", "station"), ghi_true, {
                "units": "W m-2", "standard_name": "surface_downwelling_shortwave_flux_in_air",
                "long_name": "true global horizontal irradiance (twin)"}),
            "ghi_clear": (("time", "station"), ghi_clear, {
                "units": "W m-2", "long_name": "clear-sky GHI, pvlib Ineichen-Perez"}),
            "kt_true": (("time", "station"), kt, {
                "units": "1", "long_name": "true clear-sky index"}),
            "power": (("time", "station"), power, {
                "units": "W", "long_name": "PV plant AC power"}),
            "cloud_base_height": (("time", "station"), cbh, {
                "units": "m", "standard_name": "cloud_base_altitude",
                "long_name": "ceilometer cloud base above the site origin (NaN: no cloud)"}),
        },
        coords={
            "time": ("time", time, {"timezone": "UTC"}),
            "station": ids,
            "station_kind": ("station", kind),
            "east": ("station", enu[:, 0], {"units": "m"}),
            "north": ("station", enu[:, 1], {"units": "m"}),
            "up": ("station", enu[:, 2], {"units": "m"}),
        },
        attrs={"source": f"skycast twin scene {sc.id}"},
    )
    return ds
