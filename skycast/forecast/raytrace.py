"""The geometric sky-imager forecast of seed chapter 6 for one issue and for a window of issues.

For every new image (section 6.2, figure 6.1):

1. the cloud classes of the image are mapped onto the plane of the cloud height (the
   "cloudmap", eq. 6.1) by :class:`skycast.motion.cloudmap.CloudMapProjector`, the same map
   the motion stage estimates the velocity on (:func:`cloud_map_from_classes`);
2. the map is advected with the filtered cloud motion to every horizon (30 s steps to 15 min
   by default, both configurable) by :func:`skycast.motion.advect.advect_many`; what comes in
   from beyond the view is unknown (255), never clear;
3. for every horizon the sun ray of every ground point of the targets is traced to the
   advected map at the sun's position at the valid time (eq. 6.2,
   :mod:`skycast.forecast.shadow`), giving each target's clear / thin / thick / unknown
   fractions, and optionally the shadow map of a ground grid;
4. the fractions become a clear-sky index (:func:`skycast.forecast.irradiance.kt_from_fractions`)
   with the modes of the last two hours of measurements (section 6.4) and persistence for the
   unknown share.

When the images say nothing the forecast says so and is persistence: no image at an issue
(``no_image``), or no cloud motion (``no_motion``: the map is used at horizon 0 only, later
horizons are unknown), or a sun too low to trace (``low_sun``). These are recorded per issue
(:data:`ISSUE_FLAGS`).

References
----------
Urquhart, B. (2014), sections 6.2-6.4 and figures 6.1-6.4.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.forecast.irradiance import Transmissivities, kt_from_fractions, transmissivities
from skycast.forecast.shadow import MAX_SUN_ZENITH_DEG, class_fractions, shadow_classes, shadow_map
from skycast.forecast.targets import ForecastTargets, ShadowGrid
from skycast.motion.advect import advect_many
from skycast.motion.cloudmap import NOT_SKY, CloudMapGrid, CloudMapProjector

__all__ = ["CloudObservation", "cloud_map_from_classes", "raytrace_fractions",
           "IssueShadows", "ISSUE_FLAGS", "horizons_grid"]

ISSUE_FLAGS = {1: "no_image", 2: "no_motion", 4: "low_sun", 8: "no_kt_history",
               16: "no_height"}
"""Bits of the per-issue ``flags`` of a ray-trace forecast (``no_image``: no cloud map; with
``no_height`` because no cloud height was known, so the image could not be mapped)."""


def horizons_grid(max_horizon_s: float = 900.0, step_s: float = 30.0) -> np.ndarray:
    """Horizons ``0, step, ..., max`` [s] (31 horizons for 15 min at 30 s, section 6.2)."""
    if not (step_s > 0 and max_horizon_s >= 0):
        raise BadInputError("horizons", f"step {step_s} s and maximum {max_horizon_s} s must "
                            "be positive")
    n = int(np.floor(max_horizon_s / step_s + 1e-9))
    return np.arange(n + 1, dtype=float) * float(step_s)


@dataclass(frozen=True)
class CloudObservation:
    """The cloud state seen at one issue time, ready to be advected and ray traced.

    Attributes
    ----------
    time : pandas.Timestamp
        Image (issue) time, UTC.
    cloud_map : ndarray (rows, cols) uint8
        Class raster on ``grid`` (0 clear, 1 thin, 2 thick, 255 unknown).
    grid : CloudMapGrid
        The map's grid in the site's ENU frame.
    layer_height_m : float
        Height of the layer on the targets' vertical datum (above the reference camera) [m].
    velocity_ms : ndarray (2,) or (2, rows, cols)
        Cloud motion (u east, v north) at the layer [m s-1]; NaN: no motion found.
    cloud_fraction : float
        Cloud fraction of the image [-] (sky condition; NaN unknown).
    """

    time: pd.Timestamp
    cloud_map: np.ndarray
    grid: CloudMapGrid
    layer_height_m: float
    velocity_ms: np.ndarray
    cloud_fraction: float = float("nan")
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        m = np.asarray(self.cloud_map)
        if m.dtype != np.uint8 or m.shape != self.grid.shape:
            raise BadInputError(f"cloud map {self.time}", f"uint8 raster of shape "
                                f"{self.grid.shape} expected, got {m.dtype} {m.shape}")
        if not (np.isfinite(self.layer_height_m) and self.layer_height_m > 0):
            raise BadInputError(f"cloud map {self.time}", f"layer height "
                                f"{self.layer_height_m!r} m must be positive")
        v = np.asarray(self.velocity_ms, dtype=np.float64)
        if v.shape != (2,) and v.shape != (2, *self.grid.shape):
            raise BadInputError(f"cloud motion {self.time}", f"velocity of shape {v.shape}: "
                                f"(2,) or (2, {self.grid.shape[0]}, {self.grid.shape[1]})")
        object.__setattr__(self, "velocity_ms", v)

    @property
    def has_motion(self) -> bool:
        return bool(np.isfinite(self.velocity_ms).all())


def cloud_map_from_classes(classes: np.ndarray, projector: CloudMapProjector) -> np.ndarray:
    """Cloud classes (h, w) uint8 of an image on the projector's map (eq. 6.1, nearest cell)."""
    c = np.asarray(classes)
    if c.dtype != np.uint8:
        raise BadInputError("cloud classes", f"uint8 class raster expected, got {c.dtype}")
    return projector.to_map(c, nearest=True)


@dataclass(frozen=True)
class IssueShadows:
    """Ray-trace result of one issue: fractions (q, T, 4) and optional shadow maps (q, ny, nx)."""

    fractions: np.ndarray
    shadow_maps: np.ndarray | None
    flags: int


def _unknown(q: int, targets: ForecastTargets) -> np.ndarray:
    f = np.zeros((q, targets.n_targets, 4))
    f[..., 3] = 1.0
    return f


def raytrace_fractions(obs: CloudObservation | None, targets: ForecastTargets, horizons_s,
                       sun_zenith_deg, sun_azimuth_deg, *, step_s: float = 30.0,
                       shadow_grid: ShadowGrid | None = None, keep_maps: bool = False,
                       max_sun_zenith_deg: float = MAX_SUN_ZENITH_DEG) -> IssueShadows:
    """Steps 2-3 of the module docstring for one issue.

    Parameters
    ----------
    obs : CloudObservation or None
        The issue's cloud map and motion (None: no image, all unknown).
    targets : ForecastTargets
    horizons_s : array_like (q,)
        Horizons [s], increasing, from the image time.
    sun_zenith_deg, sun_azimuth_deg : array_like (q,)
        Sun at each valid time [deg].
    step_s : float
        Advection step of dense motion fields [s] (a uniform velocity is advected exactly).
    shadow_grid : ShadowGrid, optional
        Ground grid for shadow maps; polygon targets rasterised on it read their classes off
        the map.
    keep_maps : bool
        Return the shadow maps (q, ny, nx) uint8 (needs ``shadow_grid``).

    Returns
    -------
    IssueShadows
    """
    h = np.asarray(horizons_s, dtype=np.float64)
    if h.ndim != 1 or h.size == 0 or np.any(np.diff(h) <= 0) or h[0] < 0:
        raise BadInputError("horizons", "horizons must be non-negative and increasing [s]")
    zen = np.broadcast_to(np.asarray(sun_zenith_deg, float), h.shape)
    az = np.broadcast_to(np.asarray(sun_azimuth_deg, float), h.shape)
    q = h.size
    if keep_maps and shadow_grid is None:
        raise BadInputError("shadow maps", "keep_maps needs a shadow grid")
    if obs is None:
        return IssueShadows(_unknown(q, targets), None, 1)
    flags = 0
    if obs.has_motion:
        maps = advect_many(obs.cloud_map, obs.velocity_ms, h, spacing_m=obs.grid.spacing_m,
                           step_s=step_s)
    else:  # no motion: only the nowcast is known
        flags |= 2
        blank = np.full(obs.grid.shape, NOT_SKY, np.uint8)
        maps = [obs.cloud_map if hk == 0 else blank for hk in h]
    on_grid = None
    if shadow_grid is not None and targets.grid_cells is not None:
        on_grid = targets.grid_cells[:, 0] >= 0
        flat = targets.grid_cells[on_grid, 0] * shadow_grid.shape[1] + \
            targets.grid_cells[on_grid, 1]
        off_pts = targets.points_enu_m[~on_grid]
        all_on = bool(on_grid.all())
    fr = np.empty((q, targets.n_targets, 4))
    smaps = np.empty((q, *shadow_grid.shape), np.uint8) if keep_maps else None
    for k in range(q):
        if not zen[k] < max_sun_zenith_deg:
            flags |= 4
        need_map = keep_maps or (on_grid is not None and on_grid.any())
        if need_map:
            sm = shadow_map(maps[k], obs.grid, obs.layer_height_m, shadow_grid, zen[k], az[k],
                            max_zenith_deg=max_sun_zenith_deg)
            if keep_maps:
                smaps[k] = sm
        if on_grid is not None:
            if all_on:
                cls = np.take(sm.reshape(-1), flat)
            else:
                cls = np.empty(targets.n_points, np.uint8)
                cls[on_grid] = np.take(sm.reshape(-1), flat)
            if not all_on:
                cls[~on_grid] = shadow_classes(maps[k], obs.grid, obs.layer_height_m, off_pts,
                                               zen[k], az[k], max_zenith_deg=max_sun_zenith_deg)
        else:
            cls = shadow_classes(maps[k], obs.grid, obs.layer_height_m,
                                 targets.factored_points, zen[k], az[k],
                                 max_zenith_deg=max_sun_zenith_deg)
        fr[k] = class_fractions(cls, targets)
    return IssueShadows(fr, smaps, flags)


def issue_kt(shadows: IssueShadows, trans: Transmissivities, fill_kt) -> np.ndarray:
    """Clear-sky index (q, T) of one issue from its fractions (step 4)."""
    return kt_from_fractions(shadows.fractions, trans, fill_kt)


__all__ += ["issue_kt", "transmissivities"]
