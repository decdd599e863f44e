"""Stray light of the twin's cameras (seed section 2.5.7).

The seed measured stray light on a clear day by comparing images taken with and without a
hand-held shade blocking the direct beam: "an overall increase in measured intensity averaging
12 % across the image", "concentric ring-like reflections off the front face of the camera lens
that reflect off the inner-surface of the dome", "particularly strong (and bluish) forward
scattering off the dome" and "sharp reflections off of elements in the optical assembly, visible
as spots along the intersection of the solar principal plane and the image plane".

Two models:

- :func:`add_stray_light` (the twin's archive scenes): a veil of a quarter of ``level`` times
  the median sky radiance and two Gaussian ghosts on the line through the sun and the principal
  point.
- :func:`stray_light_radiance` with a :class:`StrayLightSpec` (characterisation scenes): a
  neutral veil, a bluish forward-scattering halo around the sun, concentric rings about the
  principal point (strongest on the sun's side) and neutral spots along the solar principal
  plane, each scaled so that its share of the mean residual fractional intensity
  ``(I2 - I1) / I1`` over the sky is known; the whole scales with the sun's direct
  transmission. The fractional map it implies is the planted truth of a shade experiment.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

if TYPE_CHECKING:  # render imports this module
    from skycast.twin.render import CameraView
    from skycast.twin.world import SkyState

__all__ = ["add_stray_light", "StrayLightSpec", "stray_light_radiance", "scattering_angle_deg"]


def add_stray_light(rgb_img: np.ndarray, view: CameraView, state: SkyState, *,
                    level: float = 0.12, sun_transmission: float = 1.0) -> np.ndarray:
    """Veiling glare and sun ghosts (seed section 2.5.7), in place on an (h, w, 3) radiance image.

    A veil of ``level / 4`` of the median radiance of the field of view everywhere in it, and two
    Gaussian ghosts on the line through the sun and the principal point (at -0.5 and -1.0 times
    the sun's offset), each peaking at ``2 level`` of the median radiance, scaled by the sun's
    direct transmission.
    """
    if level <= 0:
        return rgb_img
    valid = view.valid
    sub = rgb_img[::4, ::4][valid[::4, ::4]]  # a 1-in-16 subsample is plenty for the median
    mean = np.nan_to_num(np.nanmedian(sub, axis=0))
    rgb_img[valid] += (0.25 * level * mean).astype(np.float32)
    sx, sy = view.sun_pixel(state)
    if not (np.isfinite(sx) and sun_transmission > 0.01):
        return rgb_img
    x0, y0 = view.model.x0_px, view.model.y0_px
    h, w = view.shape
    sig = 0.04 * view.camera.horizon_radius_px
    amp = (2.0 * level * sun_transmission * mean).astype(np.float32)
    for k in (0.5, 1.0):
        gx, gy = x0 - k * (sx - x0), y0 - k * (sy - y0)
        r0, r1 = max(int(gy - 4 * sig), 0), min(int(gy + 4 * sig) + 2, h)
        c0, c1 = max(int(gx - 4 * sig), 0), min(int(gx + 4 * sig) + 2, w)
        if r0 >= r1 or c0 >= c1:
            continue
        yy, xx = np.ogrid[r0:r1, c0:c1]
        g = np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * sig * sig)).astype(np.float32)
        g *= valid[r0:r1, c0:c1]
        rgb_img[r0:r1, c0:c1] += g[..., None] * amp
    return rgb_img


class StrayLightSpec(BaseModel):
    """Planted stray light of a characterisation scene (seed section 2.5.7, fig. 2.12).

    ``level`` is the mean of ``(I2 - I1) / I1`` over the sky pixels with the sun unobstructed
    (seed: 12 %); the shares split it among the components and sum to 1.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    level: float = Field(0.12, ge=0, le=1)
    veil_share: float = Field(0.55, ge=0, le=1)
    halo_share: float = Field(0.25, ge=0, le=1)
    ring_share: float = Field(0.10, ge=0, le=1)
    spot_share: float = Field(0.10, ge=0, le=1)
    halo_width_deg: float = Field(10.0, gt=0, description="e-folding scattering angle [deg]")
    halo_colour: tuple[float, float, float] = Field(
        (0.75, 0.95, 1.3), description="Relative R, G, B of the forward scattering (bluish)")
    ring_radii: tuple[float, ...] = Field(
        (0.3, 0.5, 0.7), description="Ring radii about the principal point [horizon radii]")
    ring_width: float = Field(0.015, gt=0, description="Ring Gaussian sigma [horizon radii]")
    spot_positions: tuple[float, ...] = Field(
        (-1.0, -0.5, 0.4, 0.75),
        description="Spots on the principal plane, in multiples of the sun's offset from the "
                    "principal point (negative: opposite the sun)")
    spot_sigma: float = Field(0.03, gt=0, description="Spot Gaussian sigma [horizon radii]")

    @model_validator(mode="after")
    def _shares(self) -> StrayLightSpec:
        tot = self.veil_share + self.halo_share + self.ring_share + self.spot_share
        if abs(tot - 1.0) > 1e-6:
            raise ValueError(f"stray-light shares must sum to 1, got {tot:.6f}")
        return self


def scattering_angle_deg(view: CameraView, state: SkyState) -> np.ndarray:
    """Angle between every pixel's view direction and the sun [deg], (h, w), NaN off the sky
    (:func:`skycast.geometry.rays.scattering_angle_deg` on the camera's view)."""
    from skycast.geometry.rays import scattering_angle_deg as chi

    return chi(view.zenith_deg, view.azimuth_deg, state.sun_zenith_deg,
               state.sun_azimuth_deg).astype(np.float32)


def stray_light_radiance(sky_rgb: np.ndarray, view: CameraView, state: SkyState,
                         spec: StrayLightSpec, *, sun_transmission: float = 1.0) -> np.ndarray:
    """Stray radiance [W m-2 sr-1] added to a sky image by the direct beam, (h, w, 3) float32.

    Parameters
    ----------
    sky_rgb : (h, w, 3) radiance of the sky without stray light [W m-2 sr-1]
    view, state : the camera and the sky state (sun position)
    spec : the planted components
    sun_transmission : direct transmission toward the sun [1]; 0 (shaded or overcast) gives none

    Returns
    -------
    (h, w, 3) float32, zero outside the field of view. With transmission 1 the mean over the
    sky pixels of ``mean_c(stray) / mean_c(sky)`` is ``spec.level`` (each component its share).
    """
    h, w = view.shape
    out = np.zeros((h, w, 3), np.float32)
    valid = view.valid
    if spec.level <= 0 or sun_transmission <= 0:
        return out
    sx, sy = view.sun_pixel(state)
    sky_lum = np.nan_to_num(sky_rgb.mean(axis=-1)).astype(np.float64)
    ok = valid & (sky_lum > 0)
    if not ok.any():
        return out
    x0, y0 = view.model.x0_px, view.model.y0_px
    rad = view.camera.horizon_radius_px
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    comps: list[tuple[float, np.ndarray, np.ndarray]] = []
    neutral = np.ones(3, np.float64)
    comps.append((spec.veil_share, np.ones((h, w)), neutral))
    sun_in_view = bool(np.isfinite(sx))
    if spec.halo_share:
        chi = np.nan_to_num(scattering_angle_deg(view, state), nan=180.0).astype(np.float64)
        comps.append((spec.halo_share, np.exp(-chi / spec.halo_width_deg),
                      np.asarray(spec.halo_colour, np.float64)))
    if spec.ring_share:
        r = np.hypot(xx - x0, yy - y0) / rad
        ring = sum(np.exp(-0.5 * ((r - rk) / spec.ring_width) ** 2) for rk in spec.ring_radii)
        if sun_in_view:  # strongest on the sun's side of the image
            ang = np.arctan2(yy - y0, xx - x0) - np.arctan2(sy - y0, sx - x0)
            ring = ring * (0.5 + 0.5 * np.cos(ang))
        comps.append((spec.ring_share, ring, neutral))
    if spec.spot_share and sun_in_view:
        sig = spec.spot_sigma * rad
        spot = np.zeros((h, w))
        for k in spec.spot_positions:
            gx, gy = x0 + k * (sx - x0), y0 + k * (sy - y0)
            spot += np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * sig * sig))
        comps.append((spec.spot_share, spot, neutral))
    for share, pattern, colour in comps:
        if share <= 0:
            continue
        p = np.where(valid, pattern, 0.0)
        lum = p * colour.mean()
        frac = float(np.mean(lum[ok] / sky_lum[ok]))
        if frac <= 0:
            continue
        scale = spec.level * share * sun_transmission / frac
        out += (scale * p[..., None] * colour[None, None, :]).astype(np.float32)
    return out
