"""Shadow ray tracing (seed eqs. 6.2-6.3): the cloud map's class where each ground point's sun
ray crosses the cloud layer.

"For each latitude, longitude coordinate, a ray is traced along the vector to the sun and the
intersection with the cloudmap is determined. If the intersected point is clear, that ground
location is deemed clear, whereas if the intersection is cloudy, the ground point is deemed
shaded" (section 6.2). The ray from a ground point ``x_g`` at height ``h`` meets the layer at
height ``H`` at ``x_s = x_g + (H - h) tan(theta_s) (sin phi_s, cos phi_s)`` (eq. 6.2), computed
by :func:`skycast.geometry.rays.sun_ray_layer_points`; the class there (0 clear, 1 thin,
2 thick, 255 unknown: outside the map, not seen, or advected in from beyond the view) is the
ground point's state. Eq. 6.3 is the same relation in latitude / longitude degrees; skycast
works in the site's ENU frame, where it is eq. 6.2.

For a regular grid of 1,600 x 1,600 cells the ray trace is linear in the ground position: the
intersection of every cell is its own position plus ``(H - h)`` times the offset of a unit
height difference, ``d = sun_ray_layer_points(0, 1 m, theta_s, phi_s)``; with one ground
height the map's rows and columns separate and a shadow map is one gather of the cloud map
(with a height per cell it is one ``cv2.remap``). Both equal the direct call
(tests/skycast/forecast/test_forecast_shadow.py).

Class codes follow CONVENTIONS.md. Lookups are nearest-cell: the cloud map is a class raster.

References
----------
Urquhart, B. (2014), sections 6.2-6.3, eqs. 6.2-6.3.
Chow, C. W. et al. (2011). Intra-hour forecasting with a total sky imager at the UC San Diego
solar energy testbed. Solar Energy 85(11), 2881-2893. doi:10.1016/j.solener.2011.08.025
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.forecast.targets import FactoredPoints, ForecastTargets, ShadowGrid
from skycast.geometry.rays import sun_ray_layer_points
from skycast.motion.cloudmap import NOT_SKY, CloudMapGrid

__all__ = ["unit_height_offset", "shadow_classes", "shadow_map", "class_fractions",
           "FRACTION_NAMES", "MAX_SUN_ZENITH_DEG"]

MAX_SUN_ZENITH_DEG = 85.0
"""Beyond this solar zenith the ray meets the layer too far away to trace (NaN: unknown)."""
FRACTION_NAMES = ("clear", "thin", "thick", "unknown")
"""Order of the class-fraction axis of :func:`class_fractions`."""


def unit_height_offset(sun_zenith_deg, sun_azimuth_deg, *,
                       max_zenith_deg: float = MAX_SUN_ZENITH_DEG) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) displacement [m per m of height] of the sun ray's layer crossing.

    ``tan(theta_s) (sin phi_s, cos phi_s)`` (eq. 6.2 for ``H - h = 1 m``), through
    :func:`skycast.geometry.rays.sun_ray_layer_points`; NaN at or beyond ``max_zenith_deg``.
    """
    return sun_ray_layer_points(np.zeros(3), 1.0, sun_zenith_deg, sun_azimuth_deg,
                                max_zenith_deg=max_zenith_deg)


def _check_map(cloud_map: np.ndarray, grid: CloudMapGrid) -> np.ndarray:
    m = np.asarray(cloud_map)
    if m.dtype != np.uint8 or m.shape != grid.shape:
        raise BadInputError("cloud map", f"expected a uint8 class raster of shape {grid.shape}, "
                            f"got {m.dtype} {m.shape}")
    return m


def shadow_classes(cloud_map: np.ndarray, grid: CloudMapGrid, layer_height_m: float,
                   ground_enu_m, sun_zenith_deg: float, sun_azimuth_deg: float, *,
                   max_zenith_deg: float = MAX_SUN_ZENITH_DEG) -> np.ndarray:
    """Class of the cloud map where each ground point's sun ray meets the layer (eq. 6.2).

    Parameters
    ----------
    cloud_map : ndarray (rows, cols) uint8
        Class raster on ``grid`` (rows along north; 0 clear, 1 thin, 2 thick, 255 unknown).
    grid : skycast.motion.cloudmap.CloudMapGrid
    layer_height_m : float
        Layer height on the ground points' vertical datum (above the reference camera) [m].
    ground_enu_m : array_like (N, 3) or FactoredPoints
        Ground points (east, north, up) [m]; as :class:`~skycast.forecast.targets.
        FactoredPoints` (the same classes) the crossings are computed for their distinct
        (east, up) and (north, up) pairs only.
    sun_zenith_deg, sun_azimuth_deg : float
        Sun position at the valid time [deg].

    Returns
    -------
    ndarray (N,) uint8
        Class codes; 255 where the crossing is off the map, the sun is too low, or the point
        lies above the layer.
    """
    m = _check_map(cloud_map, grid)
    if isinstance(ground_enu_m, FactoredPoints):
        return _factored_classes(m, grid, layer_height_m, ground_enu_m, sun_zenith_deg,
                                 sun_azimuth_deg, max_zenith_deg)
    e, n = sun_ray_layer_points(np.asarray(ground_enu_m, float), float(layer_height_m),
                                float(sun_zenith_deg), float(sun_azimuth_deg),
                                max_zenith_deg=max_zenith_deg)
    col, row = grid.cell_of(e, n)
    with np.errstate(invalid="ignore"):
        ci = np.rint(col)
        ri = np.rint(row)
        ok = (ci >= 0) & (ri >= 0) & (ci < grid.n_east) & (ri < grid.n_north)  # NaN: False
    # one unknown cell past the map's last: every point off the map reads it
    flat = np.where(ok, ri * (grid.n_east + 1) + ci, grid.n_north * (grid.n_east + 1))
    return np.take(_padded(m, grid).reshape(-1), flat.astype(np.int64))


def _padded(m: np.ndarray, grid: CloudMapGrid) -> np.ndarray:
    """The map with one more row and column of unknown cells (255), where every index off
    the map is sent."""
    pad = np.full((grid.n_north + 1, grid.n_east + 1), NOT_SKY, dtype=np.uint8)
    pad[:-1, :-1] = m
    return pad


def _factored_classes(m: np.ndarray, grid: CloudMapGrid, layer_height_m: float,
                      fp: FactoredPoints, sun_zenith_deg: float, sun_azimuth_deg: float,
                      max_zenith_deg: float) -> np.ndarray:
    """:func:`shadow_classes` of factored points: the crossings' columns from the distinct
    (east, up) pairs, their rows from the (north, up) pairs (the same numbers as per point),
    an index off the map replaced by the padding's (a point whose row or column is off the
    map reads the unknown padding, as when both are tested per point)."""
    args = (float(layer_height_m), float(sun_zenith_deg), float(sun_azimuth_deg))
    e, _ = sun_ray_layer_points(fp.east_up, *args, max_zenith_deg=max_zenith_deg)
    _, n = sun_ray_layer_points(fp.north_up, *args, max_zenith_deg=max_zenith_deg)
    col, _ = grid.cell_of(e, 0.0)
    _, row = grid.cell_of(0.0, n)
    with np.errstate(invalid="ignore"):
        ci = np.rint(col)
        ri = np.rint(row)
        ci = np.where((ci >= 0) & (ci < grid.n_east), ci, grid.n_east).astype(np.int64)
        ri = np.where((ri >= 0) & (ri < grid.n_north), ri, grid.n_north).astype(np.int64)
    flat = ri[fp.north_of] * (grid.n_east + 1) + ci[fp.east_of]
    return np.take(_padded(m, grid).reshape(-1), flat)


def shadow_map(cloud_map: np.ndarray, grid: CloudMapGrid, layer_height_m: float,
               shadow_grid: ShadowGrid, sun_zenith_deg: float, sun_azimuth_deg: float, *,
               max_zenith_deg: float = MAX_SUN_ZENITH_DEG) -> np.ndarray:
    """The shadow map of a regular ground grid: :func:`shadow_classes` of every cell.

    Returns
    -------
    ndarray (n_north, n_east) uint8
        Class codes (rows along north, as the grid).
    """
    m = _check_map(cloud_map, grid)
    de, dn = unit_height_offset(sun_zenith_deg, sun_azimuth_deg, max_zenith_deg=max_zenith_deg)
    ny, nx = shadow_grid.shape
    if not (np.isfinite(de) and np.isfinite(dn)):
        return np.full((ny, nx), NOT_SKY, dtype=np.uint8)
    pad = _padded(m, grid)  # every index off the map lands on the unknown padding
    e0, n0 = grid.east_m[0], grid.north_m[0]
    s = grid.spacing_m
    ge, gn = shadow_grid.east_m, shadow_grid.north_m
    if shadow_grid.uniform_altitude:
        dh = float(layer_height_m) - float(shadow_grid.altitude_m)
        if dh < 0:
            return np.full((ny, nx), NOT_SKY, dtype=np.uint8)
        ci = np.rint((ge + dh * float(de) - e0) / s)
        ri = np.rint((gn + dh * float(dn) - n0) / s)
        ci = np.where((ci >= 0) & (ci < grid.n_east), ci, grid.n_east).astype(np.intp)
        ri = np.where((ri >= 0) & (ri < grid.n_north), ri, grid.n_north).astype(np.intp)
        # ground cells are finer than map cells: gather each run of equal indices once and
        # repeat it (equal to pad[ri[:, None], ci[None, :]], several times faster)
        rv, rn = _runs(ri)
        cv, cn = _runs(ci)
        return np.repeat(np.repeat(pad[np.ix_(rv, cv)], rn, axis=0), cn, axis=1)
    import cv2

    dh = (np.float32(layer_height_m) - np.asarray(shadow_grid.altitude_m, np.float32))
    mx = ((ge.astype(np.float32) - np.float32(e0))[None, :] + dh * np.float32(de)) / np.float32(s)
    my = ((gn.astype(np.float32) - np.float32(n0))[:, None] + dh * np.float32(dn)) / np.float32(s)
    below = dh < 0
    mx[below] = -10.0
    out = cv2.remap(m, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=NOT_SKY)
    return out


def _runs(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run-length encoding of a 1-D index sequence: (values, lengths)."""
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    return idx[starts], np.diff(np.r_[starts, idx.size])


def class_fractions(classes: np.ndarray, targets: ForecastTargets) -> np.ndarray:
    """Fractions of each target's ground points per class.

    Parameters
    ----------
    classes : ndarray (N,) uint8
        Class of every ground point of ``targets`` (in ``targets.points_enu_m`` order).
    targets : ForecastTargets

    Returns
    -------
    ndarray (T, 4) float64
        Fractions in :data:`FRACTION_NAMES` order (clear, thin, thick, unknown); rows sum to 1.
    """
    c = np.asarray(classes)
    if c.shape != (targets.n_points,):
        raise BadInputError("shadow classes", f"{c.shape} classes for {targets.n_points} "
                            "target points")
    code = np.minimum(c.astype(np.uint8, copy=False), 3)  # 0, 1, 2 and 255 -> 3 (unknown)
    counts = np.bincount(targets.code_base + code, minlength=targets.n_targets * 4)
    counts = counts.reshape(targets.n_targets, 4).astype(np.float64)
    return counts / targets.counts[:, None]
