"""Characterisation scenes: a twin camera on the lab bench and under the sky, with known truth.

A :class:`LabScene` (``kind: characterisation``, e.g. ``configs/twin/characterise.yaml``) names
one USI-like camera, its planted :class:`~skycast.twin.sensor.SensorSpec` and
:class:`~skycast.twin.stray_light.StrayLightSpec`, and the stacks a lab would record (seed
section 2.5):

- ``dark``: lens capped, many integration times, repeats (2.5.2);
- ``flat``: a uniformly lit field (an integrating sphere) at many integration times (2.5.1,
  2.5.3);
- ``linearity``: a steady thin-overcast sky at integration times a factor two apart (2.5.4);
- ``hdr``: the camera's bracket of a steady broken-cloud sky, repeated (2.5.6);
- ``stray_light``: the camera's bracket of a clear sky with and without a shade over the sun
  (2.5.7);
- ``colour``: a ColorChecker chart filling the view under uniform white light (2.5.8);
- ``sky``: timed brackets of a cloudy sky as the camera delivers them, for ingest.

:func:`lab_frames` yields every raw frame with the folder and file it belongs in (the lab-folder
contract of ``skycast.storage.lab_frames``), so the characterisation reads a twin camera exactly
as it reads a real one; :func:`lab_truth` gives the planted figures and maps. Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field

from skycast.config import SiteConfig, parse_config
from skycast.times import to_utc_timestamp
from skycast.twin.scene import Aerosol, CloudLayer, TwinCamera, TwinScene
from skycast.twin.sensor import SensorModel, SensorSpec
from skycast.twin.stray_light import StrayLightSpec, scattering_angle_deg

__all__ = ["LabScene", "parse_lab_scene", "is_lab_scene", "LabFrameItem", "LabContext",
           "lab_context", "lab_frames", "lab_truth", "chart_layout", "instrument_yaml"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True)


class DarkStack(_Model):
    exposure_times_ms: tuple[float, ...] = Field(min_length=2)
    repeats: int = Field(10, ge=2)


class FlatStack(_Model):
    exposure_times_ms: tuple[float, ...] = Field(min_length=2)
    repeats: int = Field(10, ge=2)
    radiance_w_m2_sr: float = Field(50.0, gt=0, description="Uniform source radiance")
    colour: tuple[float, float, float] = Field((0.85, 1.0, 0.75), description="Relative R, G, B")


class SkyStack(_Model):
    time_utc: str
    exposure_times_ms: tuple[float, ...] | None = Field(
        None, description="Integration times; None: the camera's bracket")
    repeats: int = Field(5, ge=1)
    layers: tuple[CloudLayer, ...] = ()
    aerosol: Aerosol = Aerosol()


class StrayStack(_Model):
    time_utc: str
    repeats: int = Field(2, ge=1)
    shade_radius_deg: float = Field(6.0, gt=0.5, le=30)
    shade_fraction: float = Field(0.03, ge=0, le=0.5,
                                  description="Shade radiance / median sky radiance")
    aerosol: Aerosol = Aerosol()


class ChartStack(_Model):
    exposure_times_ms: tuple[float, ...] | None = None
    repeats: int = Field(2, ge=1)
    white_radiance_w_m2_sr: float = Field(40.0, gt=0)


class SkyCaptures(_Model):
    times_utc: tuple[str, ...] = Field(min_length=1)
    layers: tuple[CloudLayer, ...] = ()
    aerosol: Aerosol = Aerosol()


class LabScene(_Model):
    """A characterisation scene (module docstring)."""

    kind: Literal["characterisation"]
    id: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")
    description: str | None = None
    site: SiteConfig
    camera: TwinCamera
    sensor: SensorSpec = SensorSpec()
    stray_light: StrayLightSpec = StrayLightSpec()
    seed: int = 0
    dark: DarkStack | None = None
    flat: FlatStack | None = None
    linearity: SkyStack | None = None
    hdr: SkyStack | None = None
    stray: StrayStack | None = None
    colour: ChartStack | None = None
    sky: SkyCaptures | None = None


def is_lab_scene(data: Mapping[str, Any]) -> bool:
    """True for a mapping whose ``kind`` is ``characterisation``."""
    return isinstance(data, Mapping) and data.get("kind") == "characterisation"


def parse_lab_scene(data, *, source: str = "<scene>") -> LabScene:
    """Validate a characterisation scene (YAML text or mapping); ConfigError names the field."""
    return parse_config(data, LabScene, source=source)


@dataclass
class LabFrameItem:
    """One raw frame and where it goes: ``<folder>/<exposure>ms_<repeat>.png`` (or, for sky
    captures, ``<folder>/<name>``)."""

    folder: str
    exposure_ms: float
    repeat: int
    frame: np.ndarray
    name: str | None = None


@dataclass
class LabContext:
    """The camera of a lab scene, prepared once: sensor model, view, and scene helpers."""

    scene: LabScene
    model: SensorModel
    view: Any

    def twin_scene(self, layers=(), aerosol: Aerosol | None = None) -> TwinScene:
        return TwinScene(id=f"{self.scene.id}-sky", site=self.scene.site,
                         cameras=(self.scene.camera,), layers=tuple(layers),
                         aerosol=aerosol or Aerosol(stray_light=0.0), seed=self.scene.seed)


def lab_context(scene: LabScene) -> LabContext:
    from skycast.twin.render import prepare_camera

    model = SensorModel.build(scene.camera, scene.sensor, seed=scene.seed)
    return LabContext(scene, model, prepare_camera(scene.camera))


def _rng(scene: LabScene, *key: int) -> np.random.Generator:
    return np.random.default_rng([scene.seed, 77, *key])


def _sky_radiance(ctx: LabContext, time_utc: str, layers, aerosol: Aerosol, *,
                  shade: StrayStack | None = None, shaded: bool = False,
                  stray_out: list | None = None) -> np.ndarray:
    from skycast.twin.generate import radiance_image
    from skycast.twin.world import TwinWorld

    sc = ctx.twin_scene(layers, aerosol)
    state = TwinWorld(sc).state(pd.Timestamp(time_utc))
    rgb, _ = radiance_image(ctx.view, state, sc, stray=ctx.scene.stray_light,
                            shade_stray=shaded, stray_out=stray_out)
    if shaded and shade is not None:
        chi = scattering_angle_deg(ctx.view, state)
        disc = ctx.view.valid & (np.nan_to_num(chi, nan=180.0) < shade.shade_radius_deg)
        med = np.median(rgb[ctx.view.valid], axis=0)
        rgb[disc] = (shade.shade_fraction * med).astype(np.float32)
    return rgb


def chart_layout(shape: tuple[int, int], rows: int = 4, cols: int = 6, *,
                 gap_fraction: float = 0.15) -> np.ndarray:
    """(rows x cols, 4) patch boxes ``row0, row1, col0, col1`` filling an (H, W) image."""
    h, w = shape
    ph, pw = h / rows, w / cols
    gh, gw = ph * gap_fraction / 2, pw * gap_fraction / 2
    boxes = []
    for r in range(rows):
        for c in range(cols):
            boxes.append((int(round(r * ph + gh)), int(round((r + 1) * ph - gh)),
                          int(round(c * pw + gw)), int(round((c + 1) * pw - gw))))
    return np.asarray(boxes, np.int64)


def _chart_radiance(shape: tuple[int, int], white: float) -> tuple[np.ndarray, np.ndarray]:
    from skycast.characterise.colour import reference_linear_rgb

    ref = reference_linear_rgb()
    boxes = chart_layout(shape)
    img = np.full(shape + (3,), 0.02 * white, np.float32)  # dark chart frame
    for (r0, r1, c0, c1), rgb in zip(boxes, ref, strict=True):
        img[r0:r1, c0:c1] = (rgb * white).astype(np.float32)
    return img, boxes


def _times_s(ms: tuple[float, ...] | None, cam: TwinCamera) -> list[float]:
    return [t / 1e3 for t in ms] if ms else list(cam.exposure_times_s)


def lab_frames(ctx: LabContext) -> Iterator[LabFrameItem]:
    """Every raw frame of the scene's stacks, stack by stack (module docstring).

    Folders: ``dark``, ``flat``, ``linearity``, ``hdr``, ``stray/shaded``, ``stray/unshaded``,
    ``colour``, ``sky``. Each frame has its own noise; a stack's scene is frozen (steady).
    """
    sc, m = ctx.scene, ctx.model
    h, w = m.shape
    if sc.dark is not None:
        zero = np.zeros((h, w), np.float32)
        for k, ms in enumerate(sc.dark.exposure_times_ms):
            rng = _rng(sc, 1, k)
            for r in range(sc.dark.repeats):
                yield LabFrameItem("dark", ms, r, m.expose(zero, ms / 1e3, rng=rng))
    if sc.flat is not None:
        f = sc.flat
        rgb = np.ones((h, w, 3), np.float32) * (np.asarray(f.colour, np.float32)
                                                * np.float32(f.radiance_w_m2_sr))
        rate = m.photo_rate(rgb)
        for k, ms in enumerate(f.exposure_times_ms):
            rng = _rng(sc, 2, k)
            for r in range(f.repeats):
                yield LabFrameItem("flat", ms, r, m.expose(rate, ms / 1e3, rng=rng))
    for name, stack, key in (("linearity", sc.linearity, 3), ("hdr", sc.hdr, 4)):
        if stack is None:
            continue
        rgb = _sky_radiance(ctx, stack.time_utc, stack.layers, stack.aerosol)
        rate = m.photo_rate(rgb)
        smear = m.smear_e(rate)
        for k, t in enumerate(_times_s(stack.exposure_times_ms, sc.camera)):
            rng = _rng(sc, key, k)
            for r in range(stack.repeats):
                yield LabFrameItem(name, t * 1e3, r, m.expose(rate, t, rng=rng, smear=smear))
    if sc.stray is not None:
        st = sc.stray
        for sub, shaded in (("stray/shaded", True), ("stray/unshaded", False)):
            rgb = _sky_radiance(ctx, st.time_utc, (), st.aerosol, shade=st, shaded=shaded)
            rate = m.photo_rate(rgb)
            smear = m.smear_e(rate)
            for k, t in enumerate(sc.camera.exposure_times_s):
                rng = _rng(sc, 5 if shaded else 6, k)
                for r in range(st.repeats):
                    yield LabFrameItem(sub, t * 1e3, r, m.expose(rate, t, rng=rng, smear=smear))
    if sc.colour is not None:
        ch = sc.colour
        rgb, _ = _chart_radiance((h, w), ch.white_radiance_w_m2_sr)
        rate = m.photo_rate(rgb)
        smear = m.smear_e(rate)
        for k, t in enumerate(_times_s(ch.exposure_times_ms, sc.camera)):
            rng = _rng(sc, 7, k)
            for r in range(ch.repeats):
                yield LabFrameItem("colour", t * 1e3, r, m.expose(rate, t, rng=rng, smear=smear))
    if sc.sky is not None:
        for i, tu in enumerate(sc.sky.times_utc):
            rgb = _sky_radiance(ctx, tu, sc.sky.layers, sc.sky.aerosol)
            rate = m.photo_rate(rgb)
            smear = m.smear_e(rate)
            stamp = to_utc_timestamp(tu, source="sky time").strftime("%Y-%m-%dT%H-%M-%S")
            for k, t in enumerate(sc.camera.exposure_times_s):
                ms = t * 1e3
                yield LabFrameItem("sky", ms, 0, m.expose(rate, t, rng=_rng(sc, 8, i, k),
                                                          smear=smear),
                                   name=f"{stamp}_{ms:g}ms.png")


def _recorded_dark_current(ctx: LabContext, ok: np.ndarray) -> float:
    """Median over ``ok`` pixels of the least-squares slope of the noise-free recorded dark
    signal against the dark stack's integration times [counts s-1] (the response's low-signal
    gain deficit applies to dark signal as to light)."""
    m = ctx.model
    ms = ctx.scene.dark.exposure_times_ms if ctx.scene.dark else (1.0, 1000.0)
    t = np.asarray(ms, np.float64) / 1e3
    tc = t - t.mean()
    num = np.zeros(m.shape)
    for tk, w in zip(t, tc, strict=True):
        num += w * m.dark_counts(tk)
    return float(np.median((num / np.sum(tc * tc))[ok]))


def lab_truth(ctx: LabContext, *, tolerance: float = 0.01) -> tuple[dict, dict[str, np.ndarray]]:
    """The planted figures (JSON-safe) and maps of a lab scene.

    Figures: gain (averaged over the pixels of the two A/D halves, as a photon transfer curve
    of the whole sensor measures it; ``gain_counts_per_e_halves`` each), read noise, full well, saturation, dark bias and current (median of the
    ordinary pixels at the sensor temperature: as recorded, i.e. through the response's low-
    signal gain deficit, and as planted in electrons), hot pixels, PRNU, linear window, dynamic range,
    colour matrix (the inverse of the camera's cross-talk, rows = outputs) and the stray-light
    mean (the planted ``(I2 - I1) / I1`` over the sky outside the shade, noise-free).
    Maps: ``bias``, ``dark_rate_e_per_s``, ``hot``, ``prnu``, ``flat`` (what a uniform flat
    measures, mean 1 per channel), ``stray_fraction`` (NaN outside), and per sky capture
    ``sky_radiance/<stamp>`` (the radiance reaching the sensor [W m-2 sr-1]).
    """
    sc, m = ctx.scene, ctx.model
    sp = sc.sensor
    g = sp.gain_counts_per_e
    ok = ~m.hot
    flat = m.flat.astype(np.float64)
    flat_n = np.empty_like(flat)
    for c in range(3):
        sel = m.channels == c
        flat_n[sel] = flat[sel] / flat[sel].mean()
    pr = m.prnu[ok].astype(np.float64)
    sat = m.saturation_counts()
    lo, hi = m.linear_window_counts(tolerance)
    g_mean = g * float(np.mean(m.half_gain))  # the two A/D halves' gains, pixel-averaged
    figs: dict[str, Any] = {
        "gain_counts_per_e": g_mean,
        "gain_e_per_count": 1.0 / g_mean,
        "gain_counts_per_e_halves": [g, g * sp.half_gain_ratio],
        "read_noise_counts": sp.read_noise_counts,
        "full_well_e": sp.full_well_e,
        "saturation_counts": sat,
        "saturation_e": sat / g,
        "bias_counts": float(np.mean(m.bias)),
        "dark_current_counts_per_s": _recorded_dark_current(ctx, ok),
        "dark_current_planted_counts_per_s": float(np.median(m.dark_rate[ok]) * g),
        "dark_current_e_per_s": float(np.median(m.dark_rate[ok])),
        "temperature_c": sp.temperature_c,
        "dark_doubling_c": sp.dark_doubling_c,
        "hot_pixels": int(m.hot.sum()),
        "prnu_percent": float(100 * np.std(pr / pr.mean())),
        "linear_window_counts": [lo, hi],
        "linear_window_tolerance": tolerance,
        "dynamic_range_db": float(20 * np.log10(sat / sp.read_noise_counts))
        if sp.read_noise_counts > 0 else None,
        "half_gain_ratio": sp.half_gain_ratio,
        "image_size": list(sc.camera.image_size),
        "bayer_pattern": sc.camera.bayer_pattern,
        "exposure_times_s": list(sc.camera.exposure_times_s),
    }
    if sp.colour_matrix is not None:
        figs["color_correction_matrix"] = np.linalg.inv(np.asarray(sp.colour_matrix)).tolist()
    maps: dict[str, np.ndarray] = {"bias": m.bias, "dark_rate_e_per_s": m.dark_rate,
                                   "hot": m.hot, "prnu": m.prnu,
                                   "flat": flat_n.astype(np.float32)}
    if sc.stray is not None:
        st = sc.stray
        extra: list = []
        i2 = _sky_radiance(ctx, st.time_utc, (), st.aerosol, shade=st, stray_out=extra)
        i1 = i2 - extra[0]
        frac = np.full(m.shape, np.nan, np.float32)
        from skycast.twin.world import TwinWorld

        state = TwinWorld(ctx.twin_scene((), st.aerosol)).state(pd.Timestamp(st.time_utc))
        chi = np.nan_to_num(scattering_angle_deg(ctx.view, state), nan=180.0)
        sky = ctx.view.valid & (chi >= st.shade_radius_deg) & (i1.mean(-1) > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac[sky] = (extra[0].mean(-1) / i1.mean(-1))[sky]
        maps["stray_fraction"] = frac
        figs["stray_light_mean_fraction"] = float(np.nanmean(frac))
        figs["stray_light_level"] = sc.stray_light.level
        sx, sy = ctx.view.sun_pixel(state)
        figs["sun_xy_px"] = [sx, sy]
        figs["center_xy_px"] = [ctx.view.model.x0_px, ctx.view.model.y0_px]
        figs["stray_spot_positions"] = list(sc.stray_light.spot_positions)
    if sc.sky is not None:
        for tu in sc.sky.times_utc:
            stamp = to_utc_timestamp(tu, source="sky time").strftime("%Y-%m-%dT%H-%M-%S")
            maps[f"sky_radiance/{stamp}"] = _sky_radiance(ctx, tu, sc.sky.layers, sc.sky.aerosol)
        figs["sky_sensitivity_e_per_radiance_s"] = sp.sensitivity_e_per_radiance_s
    return figs, maps


def instrument_yaml(scene: LabScene) -> str:
    """Instrument config (YAML) of the lab camera as a deployment would have it, for ingesting
    the ``sky`` captures (``<stamp>_<ms>ms.png``), with no references (characterise adds them)."""
    cam = scene.camera
    w, h = cam.image_size
    labels = [f"{t * 1e3:g}ms" for t in cam.exposure_times_s]
    x0, y0 = cam.principal_point
    lines = [
        f"# Twin lab camera of characterisation scene {scene.id}",
        f"id: {cam.id}",
        f"site: {scene.site.id}",
        "kind: usi",
        f"image_size: [{w}, {h}]",
        f"projection: {cam.projection}",
        f"bit_depth: {scene.sensor.bit_depth}",
        f"bayer_pattern: {cam.bayer_pattern}",
        f"exposure_times_s: [{', '.join(f'{t:g}' for t in cam.exposure_times_s)}]",
        r"filename_time_regex: '(?P<ts>\d{4}-\d{2}-\d{2}T\d{2}-\d{2}-\d{2})'",
        "filename_time_format: '%Y-%m-%dT%H-%M-%S'",
        r"exposure_regex: '_(?P<exp>[0-9.]+ms)\.png$'",
        f"exposure_labels: [{', '.join(labels)}]",
        f"circle_center_xy_px: [{x0:g}, {y0:g}]",
        f"circle_radius_px: {cam.horizon_radius_px:g}",
    ]
    return "\n".join(lines) + "\n"
