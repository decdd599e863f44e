"""Semi-Lagrangian advection of a cloud map along a motion field to any horizon.

Backward scheme (Staniforth and Cote 1991; Germann and Zawadzki 2002): the value at cell
``x`` after ``h`` seconds is the value now at the departure point ``x_d`` reached by tracing the
trajectory back over ``ceil(h / step_s)`` steps of the second-order midpoint rule
``x_{k+1} = x_k - V(x_k - V(x_k) dt / 2) dt`` (one step for a uniform field, where it is
exact). The field V is sampled bilinearly at the departure points
and the map by nearest neighbour for class rasters (uint8) or bilinearly for float maps, with
``cv2.remap``. Cells whose departure point lies outside the map or on a missing cell get the
fill (255 for class rasters, NaN for floats): clouds advected in from outside the view are
unknown, not clear.

The seed advects the cloud map at 30 s intervals to a 15 min horizon (section 6.2); the same
function serves the forecast and the folder-mode check.

References
----------
Urquhart, B. (2014), section 6.2.
Germann, U., Zawadzki, I. (2002). Scale-dependence of the predictability of precipitation from
continental radar images. Part I. Mon. Wea. Rev. 130, 2859-2873.
doi:10.1175/1520-0493(2002)130<2859:SDOTPO>2.0.CO;2
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.errors import BadInputError

__all__ = ["departure_points", "sample_map", "advect", "advect_many"]


def _velocity_cells(velocity, shape: tuple[int, int], spacing_m: float) -> np.ndarray:
    """(2, rows, cols) float32 velocity in cells per second from (u, v) or a (2, r, c) field."""
    v = np.asarray(velocity, dtype=np.float32)
    if v.shape == (2,):
        v = np.broadcast_to(v[:, None, None], (2, *shape))
    if v.shape != (2, *shape):
        raise BadInputError("advect", f"velocity shape {v.shape} is neither (2,) nor (2, "
                            f"{shape[0]}, {shape[1]})")
    return np.nan_to_num(v / np.float32(spacing_m))


def departure_points(velocity, horizons_s: Sequence[float], shape: tuple[int, int], *,
                     spacing_m: float, step_s: float = 30.0
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Departure (col, row) float32 maps of every cell for each horizon (increasing) [s]."""
    import cv2

    vc = _velocity_cells(velocity, shape, spacing_m)
    ny, nx = shape
    xx, yy = np.meshgrid(np.arange(nx, dtype=np.float32), np.arange(ny, dtype=np.float32))
    uniform = bool(np.all(vc[0] == vc[0].flat[0]) and np.all(vc[1] == vc[1].flat[0]))
    out = []
    if uniform:
        for h in horizons_s:
            out.append((xx - vc[0] * np.float32(h), yy - vc[1] * np.float32(h)))
        return out
    px, py = xx.copy(), yy.copy()
    t = 0.0
    for h in horizons_s:
        if h < t:
            raise ValueError("departure_points: horizons must increase")
        while t < h - 1e-9:
            dt = np.float32(min(step_s, h - t))
            # second order (midpoint): the velocity half a step back along the trajectory
            vx = cv2.remap(vc[0], px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            vy = cv2.remap(vc[1], px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            mx, my = px - 0.5 * dt * vx, py - 0.5 * dt * vy
            vx = cv2.remap(vc[0], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            vy = cv2.remap(vc[1], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            px = px - vx * dt
            py = py - vy * dt
            t += float(dt)
        out.append((px.copy(), py.copy()))
    return out


def sample_map(cloud_map: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """A map at departure points (col ``px``, row ``py``): uint8 by nearest neighbour (255
    outside), float bilinearly (NaN outside)."""
    import cv2

    m = np.asarray(cloud_map)
    if m.dtype == np.uint8:
        return cv2.remap(m, px, py, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=255)
    return cv2.remap(m.astype(np.float32, copy=False), px, py, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)


def advect_many(cloud_map: np.ndarray, velocity, horizons_s: Sequence[float], *,
                spacing_m: float, step_s: float = 30.0) -> list[np.ndarray]:
    """The map advected to each horizon (increasing, [s]); see the module docstring.

    Parameters
    ----------
    cloud_map : ndarray (rows, cols)
        uint8 class raster (255 missing) or float map (NaN missing).
    velocity : (u, v) [m s-1] or ndarray (2, rows, cols) [m s-1]
        Uniform or dense motion (east, north).
    horizons_s : sequence of float
        Lead times [s], increasing.
    spacing_m : float
        Grid spacing [m].
    step_s : float
        Trajectory step for dense fields [s].

    Returns
    -------
    list of ndarray, same shape and dtype as ``cloud_map``
    """
    m = np.asarray(cloud_map)
    if m.ndim != 2:
        raise BadInputError("advect", f"cloud map must be 2-D, got {m.shape}")
    pts = departure_points(velocity, list(horizons_s), m.shape, spacing_m=spacing_m,
                           step_s=step_s)
    return [sample_map(m, px, py) for px, py in pts]


def advect(cloud_map: np.ndarray, velocity, horizon_s: float, *, spacing_m: float,
           step_s: float = 30.0) -> np.ndarray:
    """The map advected to one horizon [s] (:func:`advect_many`)."""
    return advect_many(cloud_map, velocity, [float(horizon_s)], spacing_m=spacing_m,
                       step_s=step_s)[0]
