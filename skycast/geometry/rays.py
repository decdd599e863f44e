"""Rays in the local east-north-up frame and their intersections with horizontal cloud layers.

One implementation for every stage: the twin renders cloud layers and shadows with it, cloud
motion and the forecast build georeferenced cloud maps with it (eq. 6.1), the forecast traces
the sun's ray from ground points to the cloud layer with it (eqs. 6.2-6.3), and stereo checks
its triangulation against it.

Conventions: zenith from the local vertical, azimuth clockwise from north [deg]; ENU metres;
layer heights on the same vertical datum as the ``up`` coordinate of the points (heights above
the site's reference camera unless a caller says otherwise). The layer is flat (no Earth
curvature): at 80 deg zenith and 2 km height the curvature drop over 11 km is about 10 m.

References
----------
Urquhart, B. (2014), eqs. 6.1-6.3 (georeferencing of the cloud map and the shadow ray trace).
"""

from __future__ import annotations

import numpy as np

__all__ = ["directions", "angles_from_directions", "scattering_angle_deg", "ViewVectors", "layer_intersection",
           "layer_to_angles", "sun_ray_layer_points"]


def directions(zenith_deg, azimuth_deg) -> np.ndarray:
    """Unit ENU vectors (..., 3) of the directions (zenith, azimuth) [deg]."""
    z = np.radians(np.asarray(zenith_deg, dtype=float))
    a = np.radians(np.asarray(azimuth_deg, dtype=float))
    sz = np.sin(z)
    return np.stack([sz * np.sin(a), sz * np.cos(a), np.cos(z)], axis=-1)


def angles_from_directions(v) -> tuple[np.ndarray, np.ndarray]:
    """(zenith_deg, azimuth_deg in [0, 360)) of ENU vectors (..., 3) (any length > 0)."""
    v = np.asarray(v, dtype=float)
    horiz = np.hypot(v[..., 0], v[..., 1])
    zen = np.degrees(np.arctan2(horiz, v[..., 2]))
    az = np.degrees(np.arctan2(v[..., 0], v[..., 1])) % 360.0
    return zen, az


class ViewVectors:
    """The unit ENU vectors of a camera's per-pixel view directions, computed once and shared
    by the images of that camera (x, y, z components, each contiguous, read-only).

    :meth:`scattering_deg` is :func:`scattering_angle_deg` for one sun position in the chord
    form ``2 arcsin(|v - s| / 2)`` of the unit vectors (equal to the haversine form to 1e-9
    deg), without recomputing the view vectors per image.
    """

    def __init__(self, zenith_deg, azimuth_deg) -> None:
        z = np.asarray(zenith_deg)
        a = np.asarray(azimuth_deg)
        if z.shape != a.shape:
            raise ValueError(f"zenith {z.shape} and azimuth {a.shape} differ in shape")
        v = directions(z, a)
        self.shape = z.shape
        self.components = tuple(np.ascontiguousarray(v[..., i]) for i in range(3))
        for c in self.components:
            c.flags.writeable = False

    def scattering_deg(self, sun_zenith_deg: float, sun_azimuth_deg: float, *,
                       index: np.ndarray | None = None) -> np.ndarray:
        """Angle [deg] between every view direction and the sun, shape :attr:`shape` (NaN where
        the view is undefined); ``index``: only the pixels at these flat indices (the same
        values, shape of ``index``)."""
        vx, vy, vz = self.components if index is None else tuple(
            c.ravel()[index] for c in self.components)
        sx, sy, sz = directions(float(sun_zenith_deg), float(sun_azimuth_deg))
        a = vx - sx
        a *= a
        b = vy - sy
        b *= b
        a += b
        np.subtract(vz, sz, out=b)
        b *= b
        a += b
        np.sqrt(a, out=a)
        a *= 0.5
        np.minimum(a, 1.0, out=a)
        np.arcsin(a, out=a)
        a *= 360.0 / np.pi
        return a


def scattering_angle_deg(zenith_deg, azimuth_deg, sun_zenith_deg, sun_azimuth_deg) -> np.ndarray:
    """Angle [deg] between view directions and the sun (the sun-pixel or scattering angle).

    Computed with the haversine form, accurate near 0 deg (the sun disc) as well as elsewhere.
    For many images of one camera, :class:`ViewVectors` computes the view vectors once.
    """
    z1 = np.radians(np.asarray(zenith_deg, dtype=float))
    z2 = np.radians(np.asarray(sun_zenith_deg, dtype=float))
    da = np.radians(np.asarray(azimuth_deg, dtype=float) - np.asarray(sun_azimuth_deg, float))
    # elevations e = 90 - z: hav(chi) = hav(e1 - e2) + cos e1 cos e2 hav(da)
    h = np.sin((z1 - z2) / 2.0) ** 2 + np.sin(z1) * np.sin(z2) * np.sin(da / 2.0) ** 2
    return np.degrees(2.0 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0))))


def layer_intersection(origin_enu_m, zenith_deg, azimuth_deg, height_m, *,
                       max_zenith_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray]:
    """Where rays from ``origin_enu_m`` toward (zenith, azimuth) meet the plane up = height_m.

    Parameters
    ----------
    origin_enu_m : array_like, shape (3,) or (..., 3)
        Ray origins (east, north, up) [m]: a camera, or ground points tracing the sun's ray.
    zenith_deg, azimuth_deg : array_like
        Ray directions [deg], broadcast against the origins.
    height_m : float or array_like
        Height of the horizontal layer on the origins' vertical datum [m].
    max_zenith_deg : float
        Rays at or beyond this zenith (and rays pointing away from the layer) give NaN.

    Returns
    -------
    east_m, north_m : ndarray
        Intersection coordinates [m], broadcast shape; NaN where there is none.
    """
    o = np.asarray(origin_enu_m, dtype=float)
    zen = np.asarray(zenith_deg, dtype=float)
    az = np.radians(np.asarray(azimuth_deg, dtype=float))
    dh = np.asarray(height_m, dtype=float) - o[..., 2]
    with np.errstate(invalid="ignore"):
        if zen.ndim == 0:  # one direction for every origin (the sun): its tangent once
            if zen < max_zenith_deg and zen < 90.0:
                tan_z = np.tan(np.radians(zen[None]))[0]  # as an array's element would be
                d = np.where(dh >= 0.0, dh * tan_z, np.nan)
            else:
                d = np.full(dh.shape, np.nan)
        else:
            ok = (zen < max_zenith_deg) & (zen < 90.0) & (dh >= 0.0)
            d = np.where(ok, dh * np.tan(np.radians(np.where(ok, zen, 0.0))), np.nan)
    return o[..., 0] + d * np.sin(az), o[..., 1] + d * np.cos(az)


def layer_to_angles(origin_enu_m, east_m, north_m, height_m) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`layer_intersection`: the (zenith_deg, azimuth_deg) under which
    ``origin_enu_m`` sees the layer points (east_m, north_m, height_m)."""
    o = np.asarray(origin_enu_m, dtype=float)
    de = np.asarray(east_m, dtype=float) - o[..., 0]
    dn = np.asarray(north_m, dtype=float) - o[..., 1]
    du = np.asarray(height_m, dtype=float) - o[..., 2]
    zen = np.degrees(np.arctan2(np.hypot(de, dn), du))
    az = np.degrees(np.arctan2(de, dn)) % 360.0
    return zen, az


def sun_ray_layer_points(ground_enu_m, height_m, sun_zenith_deg, sun_azimuth_deg, *,
                         max_zenith_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray]:
    """Where the ray from ground points toward the sun crosses the layer (eq. 6.2).

    ``x_s = x_g + (H - h_g) tan(theta_s) (sin phi_s, cos phi_s)``: a ground point at
    ``ground_enu_m`` (..., 3) (or (..., 2) with up = 0) is shaded when the layer is cloudy at
    the returned (east_m, north_m).
    """
    g = np.asarray(ground_enu_m, dtype=float)
    if g.shape[-1] == 2:
        g = np.concatenate([g, np.zeros(g.shape[:-1] + (1,))], axis=-1)
    return layer_intersection(g, sun_zenith_deg, sun_azimuth_deg, height_m,
                              max_zenith_deg=max_zenith_deg)
