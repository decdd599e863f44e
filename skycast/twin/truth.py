"""Ground truth saved beside twin images (schema in ``docs/TWIN.md``).

Per image: the cloud class raster in image coordinates (0 clear, 1 thin, 2 thick, 255 not sky:
outside the field of view, sun disc or shadowband; CONVENTIONS.md), the sun pixel position and
the lowest cloud base on each pixel's ray. Per time: the layers' base heights, velocities and
instantaneous cover fractions.

The class of a pixel is decided by the *vertical* optical depth tau summed over the layers its
ray crosses, each averaged over the pixel's footprint on the layer (the value the rendered image
shows): 0 where tau < 0.1, 1 where 0.1 <= tau < ``thin_max_optical_depth`` (scene, default
3.6) and 2 above it. Vertical rather than slant depth keeps the class a property of the cloud
itself; footprint averaging makes pixels near the horizon, which cover hundreds of metres of
cloud, mixed rather than aliased.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from skycast.twin.render import CLOUD_MIN_OPTICAL_DEPTH, CameraView, Trace, to_image
from skycast.twin.world import SkyState

__all__ = ["CLEAR", "THIN", "THICK", "NOT_SKY", "classify_tau", "class_raster", "layer_table",
           "cloud_base_raster"]

CLEAR, THIN, THICK, NOT_SKY = 0, 1, 2, 255


def classify_tau(tau: np.ndarray, *, thin_max: float = 3.6) -> np.ndarray:
    """Cloud class (0/1/2, uint8) from the vertical optical depth of a ray (module docstring)."""
    tau = np.asarray(tau)
    out = np.where(tau >= CLOUD_MIN_OPTICAL_DEPTH, THIN, CLEAR).astype(np.uint8)
    out[tau >= thin_max] = THICK
    return out


def class_raster(view: CameraView, trace: Trace, *, thin_max: float = 3.6,
                 band: np.ndarray | None = None) -> np.ndarray:
    """The (h, w) uint8 cloud class raster of one image (255: not sky, sun disc, shadowband)."""
    cls = classify_tau(trace.tau, thin_max=thin_max)
    cls[trace.sun_disc] = NOT_SKY
    img = to_image(view, cls, fill=NOT_SKY)
    if band is not None:
        img[band] = NOT_SKY
    return img


def cloud_base_raster(view: CameraView, trace: Trace) -> np.ndarray:
    """(h, w) float32 base height [m above the origin] of the lowest cloud on each ray; NaN."""
    return to_image(view, trace.lowest_height_m)


def layer_table(state: SkyState) -> xr.Dataset:
    """Per-layer truth at one time: base height, velocity, cover, optical depth (dim ``layer``)."""
    lays = [s.layer for s in state.layers]
    ids = [lay.id for lay in lays]
    ds = xr.Dataset(
        {
            "cloud_base_height": ("layer", np.array([lay.base_height_m for lay in lays], float),
                                  {"units": "m", "long_name": "cloud base above the site origin",
                                   "standard_name": "cloud_base_altitude"}),
            "u": ("layer", np.array([lay.velocity_ms[0] for lay in lays], float),
                  {"units": "m s-1", "long_name": "cloud motion toward east"}),
            "v": ("layer", np.array([lay.velocity_ms[1] for lay in lays], float),
                  {"units": "m s-1", "long_name": "cloud motion toward north"}),
            "cloud_fraction": ("layer", np.array([s.cover_fraction for s in state.layers]),
                               {"units": "1", "long_name": "instantaneous layer cover fraction"}),
            "optical_depth": ("layer", np.array([lay.optical_depth for lay in lays], float),
                              {"units": "1", "long_name": "optical depth of cloud cores"}),
        },
        coords={"layer": np.array(ids, dtype=object)},
    )
    return ds
