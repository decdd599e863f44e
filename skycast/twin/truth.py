"""Ground truth saved beside twin images (schema in ``docs/TWIN.md``).

Per image: the cloud class raster in image coordinates (0 clear, 1 thin, 2 thick, 255 not sky:
outside the field of view, sun disc or shadowband; CONVENTIONS.md), the sun pixel position and
the lowest cloud base on each pixel's ray. Per time: the layers' base heights, velocities and
instantaneous cover fractions.

**Class rule.** Cloud is what a pixel can show. For every pixel the renderer has two radiances
through the same lens (the same stray light and point-spread function): the sky as it is, and
the same sky without its clouds (:attr:`skycast.twin.render.Trace.clear_rgb`). The cloud's
*contrast* in the pixel is the larger of the relative changes it makes to the pixel's red-blue
ratio and to its brightness (:func:`cloud_contrast`). Then

- **thick** (2): the vertical optical depth tau summed over the layers the ray crosses (each
  averaged over the pixel's footprint on the layer) reaches ``thin_max_optical_depth`` (scene,
  default 3.6): the cloud is opaque, its direct transmission ``e^-tau`` is below 3 % and what
  lies behind it is hidden (seed section 4.2.2: RBR rises with optical depth up to about 5);
- **thin** (1): not thick, and the contrast is at least :data:`VISIBLE_CONTRAST` (3 %);
- **clear** (0): otherwise.

Why contrast and not a fixed minimum optical depth: whether a veil shows depends on where it is.
In the twin's radiance model (a uniform veil at 8 km, sun 18 deg from the zenith, measured with
``skycast.twin.generate.radiance_image``), a veil of tau 0.01 raises R / B by 4 % and the
brightness by 9 % 5-20 deg from the sun (forward scattering) but only by 1 % and 1.5-2.5 %
60-180 deg from it; a veil of tau 0.1 raises them by 10 % and 12-26 % there. A fixed
threshold (the former rule: tau >= 0.1) called the glowing circumsolar veil of tau 0.05 clear
and a veil near the white horizon, dimmed by the air in front of it, cloud. Why 3 %: it is
2.5 times the per-pixel standard deviation of R / B of the noisier twin sensor (the USI-like
HDR composite 1.2 %, the TSI-like JPEG 0.8 %; brightness 0.8 % and 0.55 %; a clear sky
rendered twice with independent noise, ``test_visible_contrast_is_above_the_sensor_noise`` in
``tests/skycast/twin/test_render_truth.py``): a smaller change cannot be told from noise in one
pixel, by any method. Computing the contrast after the lens blur makes the mixed pixels at a
cloud's edge, whose light is partly cloud light, thin cloud where their contrast is visible and
clear where it is not. The rule is a property of the rendered light, not of any detection
method; the thick class stays a property of the cloud (its optical depth).

Traces without the clear reference (``clear_rgb`` None) fall back to the optical-depth rule
``tau >= CLOUD_MIN_OPTICAL_DEPTH`` (0.1) for thin cloud.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from skycast.twin.render import CLOUD_MIN_OPTICAL_DEPTH, CameraView, Trace, to_image
from skycast.twin.world import SkyState

__all__ = ["CLEAR", "THIN", "THICK", "NOT_SKY", "VISIBLE_CONTRAST", "classify_tau",
           "cloud_contrast", "class_raster", "layer_table", "layer_tables",
           "cloud_base_raster"]

CLEAR, THIN, THICK, NOT_SKY = 0, 1, 2, 255

VISIBLE_CONTRAST = 0.03
"""Smallest relative change of a pixel's R / B or brightness that counts as visible cloud [1]
(module docstring: 2.5 standard deviations of the noisier twin sensor's per-pixel R / B)."""


def classify_tau(tau: np.ndarray, *, thin_max: float = 3.6,
                 contrast: np.ndarray | None = None,
                 min_contrast: float = VISIBLE_CONTRAST) -> np.ndarray:
    """Cloud class (0/1/2, uint8) of rays from their vertical optical depth ``tau`` and, where
    given, the contrast the cloud makes (same shape; module docstring). Without ``contrast``
    thin cloud is ``tau >= CLOUD_MIN_OPTICAL_DEPTH``."""
    tau = np.asarray(tau)
    if contrast is None:
        visible = tau >= CLOUD_MIN_OPTICAL_DEPTH
    else:
        with np.errstate(invalid="ignore"):
            visible = np.asarray(contrast) >= min_contrast
    out = np.where(visible, THIN, CLEAR).astype(np.uint8)
    out[tau >= thin_max] = THICK
    return out


def cloud_contrast(rgb: np.ndarray, clear_rgb: np.ndarray) -> np.ndarray:
    """Relative contrast of cloud in each pixel, ``max(|q / q_c - 1|, |I / I_c - 1|)`` [1].

    ``q = R / B`` and ``I = (R + G + B) / 3`` of the radiance with clouds (``rgb``) and without
    (``clear_rgb``), both (..., 3) through the same lens; returns shape ``rgb.shape[:-1]``
    float32, NaN where the clear radiance is not positive.
    """
    a = np.asarray(rgb, dtype=np.float32)
    c = np.asarray(clear_rgb, dtype=np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = a[..., 0] / a[..., 2]
        qc = c[..., 0] / c[..., 2]
        i = a.mean(axis=-1)
        ic = c.mean(axis=-1)
        out = np.maximum(np.abs(q / qc - 1.0), np.abs(i / ic - 1.0))
        out = np.where((c[..., 2] > 0) & (ic > 0), out, np.nan)
    return out.astype(np.float32)


def class_raster(view: CameraView, trace: Trace, *, thin_max: float = 3.6,
                 band: np.ndarray | None = None, contrast: np.ndarray | None = None,
                 min_contrast: float = VISIBLE_CONTRAST) -> np.ndarray:
    """The (h, w) uint8 cloud class raster of one image (255: not sky, sun disc, shadowband).

    ``contrast`` is the (h, w) image of :func:`cloud_contrast` of the observed radiance (after
    stray light and lens blur; :func:`skycast.twin.generate.observed_radiance`); without it the
    contrast of each ray's own radiance is used (``trace.clear_rgb``), and without that the
    optical-depth rule (module docstring).
    """
    if contrast is not None:
        c = np.asarray(contrast)[view.valid]
    elif trace.clear_rgb is not None:
        c = cloud_contrast(trace.rgb, trace.clear_rgb)
    else:
        c = None
    cls = classify_tau(trace.tau, thin_max=thin_max, contrast=c, min_contrast=min_contrast)
    cls[trace.sun_disc] = NOT_SKY
    img = to_image(view, cls, fill=NOT_SKY)
    if band is not None:
        img[band] = NOT_SKY
    return img


def cloud_base_raster(view: CameraView, trace: Trace,
                      cloud_class: np.ndarray | None = None) -> np.ndarray:
    """(h, w) float32 base height [m above the origin] of the lowest cloud on each ray; NaN.

    With the class raster ``cloud_class``, cloud pixels whose own ray meets no cloud of optical
    depth :data:`CLOUD_MIN_OPTICAL_DEPTH` (a faint veil glowing near the sun, or the blurred
    edge of a cloud, which the contrast rule calls thin) take the base of the nearest pixel
    that has one: the cloud whose light they show.
    """
    base = to_image(view, trace.lowest_height_m)
    if cloud_class is None:
        return base
    from scipy.ndimage import distance_transform_edt

    cloud = (cloud_class == THIN) | (cloud_class == THICK)
    have = np.isfinite(base)
    miss = cloud & ~have
    if miss.any() and have.any():
        _, (iy, ix) = distance_transform_edt(~have, return_indices=True)
        base[miss] = base[iy[miss], ix[miss]]
    return base


def layer_tables(states: list[SkyState]) -> xr.Dataset:
    """:func:`layer_table` of each state, stacked along a new ``time`` dimension (no time
    coordinate): the same dataset as ``xr.concat([layer_table(s) for s in states], "time")``
    of states with the same layers, built in one go (one table per time costs about 5 ms of
    xarray bookkeeping, more than the values)."""
    if not states:
        raise ValueError("layer_tables: no states")
    one = layer_table(states[0])
    ids = [s.layer.id for s in states[0].layers]
    for st in states:
        if [s.layer.id for s in st.layers] != ids:
            return xr.concat([layer_table(x) for x in states], dim="time")
    cols = {
        "cloud_base_height": [[s.layer.base_height_m for s in st.layers] for st in states],
        "u": [[s.layer.velocity_ms[0] for s in st.layers] for st in states],
        "v": [[s.layer.velocity_ms[1] for s in st.layers] for st in states],
        "cloud_fraction": [[s.cover_fraction for s in st.layers] for st in states],
        "optical_depth": [[s.layer.optical_depth for s in st.layers] for st in states],
    }
    return xr.Dataset(
        {k: (("time", "layer"), np.array(v, dtype=one[k].dtype).reshape(len(states), len(ids)),
             one[k].attrs) for k, v in cols.items()},
        coords={"layer": one["layer"].values})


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
