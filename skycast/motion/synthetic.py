"""Evolving synthetic sky sequences with known truth, for checking motion and advection.

A rigidly moving texture is the easy case: advection wins by construction. Real clouds grow,
decay and shear, and the detector's errors that are fixed in the image (circumsolar
brightening) move with nothing. :func:`evolving_sequence` renders fisheye images of such skies:

- **Evolution**: the cloud field is a chain of independent zero-mean unit-variance k^-5/3
  Gaussian fields (:func:`skycast.twin.clouds.synthesize_field`) mixed as
  ``cos(phi) g_k + sin(phi) g_{k+1}``, ``phi = (pi / 2) (t - k T) / T`` on segment ``k`` of length
  ``T = evolution_s``, in the frame moving with the layer: the field stays unit-variance and its
  Lagrangian correlation falls to zero over ``T`` (clouds appear, grow and vanish in place).
- **Motion**: the layer moves at ``velocity_ms`` (u east, v north) plus ``shear_per_s`` times the
  northing (``u = u0 + shear * north``: a horizontally sheared flow, not a rigid shift).
- **Second layer** (optional): an independent field at ``second_height_m`` moving at
  ``second_velocity_ms``; a pixel is cloud where either layer is (the upper seen through the
  lower's gaps).
- **Fixed artefacts** (optional): a whitish circumsolar glow at a fixed image position, and a
  whitish haze band toward the horizon, that a colour-ratio detector calls cloud whatever moves.
- **Lens** (optional): images rendered through another ideal lens than the equisolid one that
  folder mode assumes, so the motion on its map is no longer a translation.
- Cloud where the field exceeds its ``1 - cover`` quantile (Gaussian: ``Phi^-1(1 - cover)``).

The camera is an ideal zenith-pointing fisheye (equisolid, eq. 3.8d, unless ``projection`` says
otherwise) with image up = north, as folder mode assumes. Pure: returns arrays (the caller writes files).

References
----------
Cahalan, R. F., Snider, J. B. (1989). Marine stratocumulus structure. Remote Sens. Environ. 28,
95-107 (the k^-5/3 spectrum). Urquhart, B. (2014), eq. 3.8d (equisolid projection).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SyntheticSequence", "evolving_sequence"]


@dataclass(frozen=True)
class SyntheticSequence:
    """Times [s], RGB images (h, w, 3) uint8, truth masks (h, w) uint8 (1 cloud, 255 off-sky).

    ``truth_advected[h]`` (for each ``h`` of ``truth_advection_s``): per frame, the truth mask of
    that frame carried ``h`` seconds along the true motion of each layer (shear included) with
    its evolution frozen: perfect-vector advection, the ceiling of any advection of a mask that
    keeps its shape.
    """

    times_s: np.ndarray
    images: list[np.ndarray]
    truth: list[np.ndarray]
    truth_advected: dict[float, list[np.ndarray]] = field(default_factory=dict)


def _layer_coords(image_px: int, height_m: float, max_zenith_deg: float = 85.0,
                  projection: str = "equisolid"):
    from skycast.camera.model import CameraModel
    from skycast.geometry.rays import layer_intersection

    m = CameraModel.simple(projection=projection, image_size=(image_px, image_px),
                           center_xy_px=((image_px - 1) / 2, (image_px - 1) / 2),
                           radius_px=0.47 * image_px)
    zen, az = m.view_directions(image_px, image_px)
    e, n = layer_intersection((0, 0, 0), zen, az, height_m, max_zenith_deg=max_zenith_deg)
    return zen, az, e, n


def _field_at(fields, spacing_m, e, n, t, u, v, evolution_s, t_pos=None):
    """The field evolved to time ``t`` and moved to time ``t_pos`` (default ``t``)."""
    import cv2

    k = min(int(t // evolution_s), len(fields) - 2)
    phi = 0.5 * np.pi * (t - k * evolution_s) / evolution_s
    tp = t if t_pos is None else t_pos
    col = np.nan_to_num((e - u * tp) / spacing_m).astype(np.float32)
    row = np.nan_to_num((n - v * tp) / spacing_m).astype(np.float32)
    a = cv2.remap(fields[k], col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    b = cv2.remap(fields[k + 1], col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return np.cos(phi) * a + np.sin(phi) * b


def evolving_sequence(n_frames: int = 60, cadence_s: float = 60.0, *, image_px: int = 240,
                      height_m: float = 1500.0, velocity_ms: tuple[float, float] = (6.0, 2.0),
                      evolution_s: float = 1800.0, cover: float = 0.68,
                      outer_scale_m: float = 4000.0, inner_scale_m: float = 300.0,
                      fast_share: float = 0.0, fast_evolution_s: float = 120.0,
                      fast_outer_scale_m: float = 800.0, shear_per_s: float = 0.0,
                      second_height_m: float | None = None,
                      second_velocity_ms: tuple[float, float] = (-4.0, 6.0),
                      second_cover: float = 0.35, second_evolution_s: float | None = None,
                      glare: bool = False,
                      haze_band: float = 0.0, projection: str = "equisolid",
                      field_px: int = 1024, spacing_m: float = 25.0, seed: int = 0,
                      truth_advection_s: tuple[float, ...] = ()) -> SyntheticSequence:
    """Render an evolving sky (module docstring).

    Parameters
    ----------
    n_frames : int
        Number of images.
    cadence_s : float
        Time between images [s].
    image_px : int
        Square image size [px]; the sky circle's radius is 0.47 of it.
    height_m : float
        Layer height [m].
    velocity_ms : (float, float)
        Layer velocity (u east, v north) [m s-1].
    evolution_s : float
        Time over which the field decorrelates completely in the moving frame [s].
    cover : float
        Cloud fraction of the (first) layer [1].
    outer_scale_m, inner_scale_m : float
        Largest structures of the field and the scale below which it is smooth [m]
        (:func:`skycast.twin.clouds.synthesize_field`).
    fast_share : float
        Variance share of a second, small-scale component (outer scale ``fast_outer_scale_m``,
        no inner scale) that moves with the layer but decorrelates over ``fast_evolution_s``:
        the small turrets and fragments that live a minute or two. ``sqrt(1 - s) g_slow +
        sqrt(s) g_fast`` keeps the field unit-variance.
    fast_evolution_s, fast_outer_scale_m : float
        Its decorrelation time [s] and outer scale [m].
    shear_per_s : float
        ``du / d(north)`` [s-1] (0: rigid motion).
    second_height_m : float or None
        Height of a second, independent layer [m] (None: one layer).
    second_velocity_ms, second_cover : (float, float), float
        Its velocity [m s-1] and cloud fraction [1].
    second_evolution_s : float or None
        Its decorrelation time [s] (None: ``evolution_s``); a slow, long-lived deck above
        short-lived cumulus is the sky where one vector per image fails.
    glare : bool
        Add a fixed circumsolar glow (sun at 35 deg zenith toward the south-west).
    haze_band : float
        Strength [0, 1] of a fixed whitish band toward the horizon (zenith angles above
        55 deg, rising to full at 75 deg), brightened where a colour-ratio detector calls
        cloud: a detector error fixed in the image that persistence gets right for free.
    projection : str
        The lens that renders the images (``equisolid``, ``equidistant``, ``stereographic``,
        ...); folder mode assumes equisolid, so another lens bends the motion on its map.
    field_px, spacing_m : int, float
        Size [cells] and spacing [m] of the periodic fields.
    seed : int
        Random seed.
    truth_advection_s : tuple of float
        Lead times [s] of the perfect-vector advection of the truth masks
        (``SyntheticSequence.truth_advected``; empty: none).

    Returns
    -------
    SyntheticSequence
    """
    from scipy.stats import norm

    from skycast.twin.clouds import synthesize_field

    dur = (n_frames - 1) * cadence_s
    nf = int(np.ceil(dur / evolution_s)) + 2
    f1 = [synthesize_field(field_px, spacing_m, outer_scale_m,
                           inner_scale_m=inner_scale_m, seed=seed + 17 * k)
          for k in range(nf)]
    nfast = int(np.ceil(dur / fast_evolution_s)) + 2
    ffast = ([synthesize_field(field_px, spacing_m, fast_outer_scale_m, seed=seed + 5000 + 17 * k)
              for k in range(nfast)] if fast_share > 0 else [])
    zen, az, e, n = _layer_coords(image_px, height_m, projection=projection)
    inside = np.isfinite(zen) & (zen <= 85.0)
    q1 = float(norm.ppf(1.0 - cover))
    two = second_height_m is not None
    evo2 = float(second_evolution_s or evolution_s)
    if two:
        f2 = [synthesize_field(field_px, spacing_m, 0.7 * outer_scale_m,
                               inner_scale_m=inner_scale_m, seed=seed + 1000 + 17 * k)
              for k in range(int(np.ceil(dur / evo2)) + 2)]
        _, _, e2, n2 = _layer_coords(image_px, float(second_height_m), projection=projection)
        q2 = float(norm.ppf(1.0 - second_cover))
    glow = np.zeros(zen.shape, np.float32)
    if glare:
        sz, sa = np.radians(35.0), np.radians(225.0)
        z, a = np.radians(np.nan_to_num(zen)), np.radians(np.nan_to_num(az))
        cosg = np.cos(z) * np.cos(sz) + np.sin(z) * np.sin(sz) * np.cos(a - sa)
        gamma = np.degrees(np.arccos(np.clip(cosg, -1, 1)))
        glow = np.exp(-((gamma / 14.0) ** 2)).astype(np.float32)
    band = np.clip((np.nan_to_num(zen) - 55.0) / 20.0, 0.0, 1.0).astype(np.float32)
    times = np.arange(n_frames) * float(cadence_s)

    def cloud_at(t, tp):
        u = velocity_ms[0] + shear_per_s * np.nan_to_num(n)
        g = _field_at(f1, spacing_m, e, n, t, u, velocity_ms[1], evolution_s, tp)
        if fast_share > 0:
            g = (np.sqrt(1 - fast_share) * g + np.sqrt(fast_share)
                 * _field_at(ffast, spacing_m, e, n, t, u, velocity_ms[1], fast_evolution_s, tp))
        c = np.clip((g - q1) * 2.0 + 0.5, 0.0, 1.0)
        cloud = g > q1
        if two:
            g2 = _field_at(f2, spacing_m, e2, n2, t, second_velocity_ms[0],
                           second_velocity_ms[1], evo2, tp)
            c = np.maximum(c, np.clip((g2 - q2) * 2.0 + 0.5, 0.0, 1.0))
            cloud |= g2 > q2
        return c, cloud

    def as_mask(cloud):
        m = cloud.astype(np.uint8)
        m[~inside] = 255
        return m

    images, truth = [], []
    adv: dict[float, list[np.ndarray]] = {float(h): [] for h in truth_advection_s}
    for t in times:
        c, cloud = cloud_at(t, t)
        c = np.maximum(c, 0.9 * glow)
        if haze_band > 0:
            c = np.maximum(c, haze_band * band)
        rgb = np.stack([90 + 150 * c, 140 + 100 * c, 220 + 25 * c], axis=-1)
        rgb[~inside] = 0
        images.append(np.clip(rgb, 0, 255).astype(np.uint8))
        truth.append(as_mask(cloud))
        for h in adv:
            adv[h].append(as_mask(cloud_at(t, t + h)[1]))
    return SyntheticSequence(times, images, truth, adv)
