"""Small twin scenes of two sky cameras: stereo truth for tests and benchmarks (no I/O).

:func:`stereo_scene` builds a :class:`~skycast.twin.scene.TwinScene` with two USI-like cameras
``baseline_m`` apart (camera 2 toward ``baseline_azimuth_deg``, 5 m lower, each with its own
small tilt, rotation and lens distortion) under one or more cloud layers;
:func:`render_pair` renders both cameras at one time with the twin's renderer
(:func:`skycast.twin.generate.render_frame`) and returns the radiance images, the truth (cloud
classes, the base height of the lowest cloud on every pixel's ray) and the true camera models
as :class:`skycast.height.pair.StereoCamera`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycast.height.pair import StereoCamera
from skycast.twin.scene import TwinScene, parse_scene

__all__ = ["TEXTURES", "stereo_scene", "layer", "StereoFrame", "render_pair"]

SITE = {"id": "twin-stereo", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}

TEXTURES: dict[str, dict] = {
    "cumulus": {"cover_fraction": 0.45, "optical_depth": 14.0, "optical_depth_spread": 0.35,
                "texture_scale_m": 3000.0},
    "altocumulus": {"cover_fraction": 0.6, "optical_depth": 8.0, "optical_depth_spread": 0.5,
                    "texture_scale_m": 1500.0, "edge_width": 0.4},
    "stratocumulus": {"cover_fraction": 0.8, "optical_depth": 20.0, "optical_depth_spread": 0.6,
                      "texture_scale_m": 6000.0},
    "cirrus": {"cover_fraction": 0.5, "optical_depth": 2.0, "optical_depth_spread": 0.5,
               "texture_scale_m": 10000.0, "edge_width": 0.8},
}
"""Cloud textures of the stereo tests: cover, core optical depth, log-normal spread of the core
depth, outer scale of the k^-5/3 spectrum (:mod:`skycast.twin.clouds`)."""


def layer(height_m: float, texture: str = "cumulus", *, seed: int = 3, lid: str = "l1") -> dict:
    """A layer mapping of :data:`TEXTURES` at ``height_m``, grid spacing height / 100 (>= 10 m),
    so that the 1024^2 periodic field spans 100 km x height / 10 km."""
    spacing = max(10.0, height_m / 100.0)
    return {"id": lid, "base_height_m": float(height_m), "grid_size": 1024,
            "grid_spacing_m": spacing, "seed": seed, **TEXTURES[texture]}


def stereo_scene(baseline_m: float, layers: list[dict], *, size_px: int = 300,
                 baseline_azimuth_deg: float = 60.0, seed: int = 7) -> TwinScene:
    """Two USI-like cameras ``baseline_m`` apart under ``layers`` (module docstring)."""
    a = np.radians(baseline_azimuth_deg)
    p2 = [float(baseline_m * np.sin(a)), float(baseline_m * np.cos(a)), -5.0]
    cams = [
        {"id": "cam1", "image_size": [size_px, size_px], "radial_k": [0.0, -0.004],
         "tilt_deg": 0.8, "tilt_azimuth_deg": 120.0, "rotation_deg": 3.0},
        {"id": "cam2", "image_size": [size_px, size_px], "position_enu_m": p2,
         "rotation_deg": -4.0, "tilt_deg": 0.5, "tilt_azimuth_deg": 300.0,
         "decentering_p": [0.0005, 0.0]},
    ]
    return parse_scene({"id": "stereo", "site": SITE, "cameras": cams, "layers": layers,
                        "seed": seed})


@dataclass
class StereoFrame:
    """One rendered camera: radiance (H, W, 3) float32, truth class raster (H, W) uint8,
    truth base height of the lowest cloud on each ray (H, W) float32 [m above camera 1's
    origin], and the camera (true model and position)."""

    radiance: np.ndarray
    cloud_class: np.ndarray
    cloud_base_m: np.ndarray
    camera: StereoCamera


def render_pair(scene: TwinScene, time: str = "2024-05-01T18:30:00Z"
                ) -> tuple[StereoFrame, StereoFrame]:
    """Render both cameras of a :func:`stereo_scene` at ``time`` (UTC)."""
    from skycast.twin.generate import render_frame
    from skycast.twin.render import prepare_camera
    from skycast.twin.world import TwinWorld

    world = TwinWorld(scene)
    state = world.state(time)
    out = []
    for cam in scene.cameras:
        view = prepare_camera(cam)
        fr = render_frame(view, state, scene, keep_radiance=True)
        out.append(StereoFrame(fr.radiance, fr.cloud_class, fr.cloud_base_m,
                               StereoCamera(view.model, tuple(cam.position_enu_m), cam.id)))
    return out[0], out[1]
