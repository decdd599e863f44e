"""Latitude, longitude and height to the site's local east-north-up frame and back (WGS 84).

The seed's forecast domain is "any set of latitude, longitude coordinates" (section 6.2), each
cell "resolved to a latitude, longitude, and altitude (altitude is obtained from a digital
elevation model)" (section 6.5.1); the ray tracer works in the site's east-north-up frame [m]
whose origin is the reference camera, and intersects each ground point's sun ray with the cloud
plane from the point's own height ``h`` (eq. 6.3). This module converts once between the two:
geodetic coordinates on the WGS 84 ellipsoid to Earth-centred Earth-fixed (ECEF) Cartesian
coordinates, then the rotation into the local tangent plane at the origin (the exact local
tangent plane, so the up coordinate of a distant point includes the Earth's curvature drop,
about ``d^2 / (2 R)``: 0.08 m at 1 km, 1.3 m at 4 km). No projection library is needed.

References
----------
Urquhart, B. (2014), sections 6.2, 6.5.1, eq. 6.3.
NIMA (2000), Department of Defense World Geodetic System 1984, TR8350.2, 3rd ed., ch. 3
(ellipsoid constants) and Hofmann-Wellenhof, B. et al. (2008), GNSS, Springer, sections 8.1
(geodetic to ECEF) and 8.2 (local level frame).
"""

from __future__ import annotations

import numpy as np

__all__ = ["WGS84_A_M", "WGS84_F", "geodetic_to_ecef", "ecef_to_geodetic", "geodetic_to_enu",
           "enu_to_geodetic", "meridian_radius_m", "prime_vertical_radius_m"]

WGS84_A_M = 6_378_137.0
"""Semi-major axis of WGS 84 [m]."""
WGS84_F = 1.0 / 298.257223563
"""Flattening of WGS 84 [1]."""
_E2 = WGS84_F * (2.0 - WGS84_F)


def prime_vertical_radius_m(lat_deg):
    """Radius of curvature in the prime vertical N(phi) [m]."""
    s = np.sin(np.radians(lat_deg))
    return WGS84_A_M / np.sqrt(1.0 - _E2 * s * s)


def meridian_radius_m(lat_deg):
    """Meridional radius of curvature M(phi) = a (1 - e^2) / (1 - e^2 sin^2 phi)^1.5 [m]."""
    s = np.sin(np.radians(lat_deg))
    return WGS84_A_M * (1.0 - _E2) / (1.0 - _E2 * s * s) ** 1.5


def geodetic_to_ecef(lat_deg, lon_deg, h_m):
    """(x, y, z) ECEF [m] of geodetic latitude, longitude [deg] and ellipsoidal height [m]."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = prime_vertical_radius_m(lat_deg)
    h = np.asarray(h_m, np.float64)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - _E2) + h) * np.sin(lat)
    return x, y, z


def ecef_to_geodetic(x, y, z, *, iterations: int = 6):
    """Latitude, longitude [deg] and ellipsoidal height [m] of ECEF (x, y, z) [m] (fixed-point
    iteration on the latitude; below 1e-9 m after 5 iterations away from the poles)."""
    x, y, z = (np.asarray(v, np.float64) for v in (x, y, z))
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - _E2))
    h = np.zeros_like(p)
    for _ in range(iterations):
        n = WGS84_A_M / np.sqrt(1.0 - _E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - _E2 * n / (n + h)))
    return np.degrees(lat), np.degrees(lon), h


def _rotation(lat0_deg: float, lon0_deg: float) -> np.ndarray:
    """Rows: the east, north and up unit vectors at the origin, in ECEF."""
    la, lo = np.radians(lat0_deg), np.radians(lon0_deg)
    return np.array([[-np.sin(lo), np.cos(lo), 0.0],
                     [-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)],
                     [np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)]])


def geodetic_to_enu(lat_deg, lon_deg, h_m, *, lat0_deg: float, lon0_deg: float,
                    h0_m: float):
    """East, north, up [m] of geodetic points in the tangent frame at (lat0, lon0, h0).

    Parameters
    ----------
    lat_deg, lon_deg : array_like, latitude [deg north] and longitude [deg east]
    h_m : array_like, height [m] (the same vertical datum as ``h0_m``)
    lat0_deg, lon0_deg, h0_m : the origin (the site's reference camera)

    Returns
    -------
    (east_m, north_m, up_m) : arrays of the broadcast shape
    """
    x, y, z = geodetic_to_ecef(lat_deg, lon_deg, h_m)
    x0, y0, z0 = geodetic_to_ecef(lat0_deg, lon0_deg, h0_m)
    d = np.stack(np.broadcast_arrays(x - x0, y - y0, z - z0))
    e, n, u = np.tensordot(_rotation(lat0_deg, lon0_deg), d, axes=1)
    return e, n, u


def enu_to_geodetic(east_m, north_m, up_m, *, lat0_deg: float, lon0_deg: float,
                    h0_m: float):
    """Latitude, longitude [deg] and height [m] of ENU points (inverse of
    :func:`geodetic_to_enu`)."""
    d = np.stack(np.broadcast_arrays(np.asarray(east_m, np.float64),
                                     np.asarray(north_m, np.float64),
                                     np.asarray(up_m, np.float64)))
    x0, y0, z0 = geodetic_to_ecef(lat0_deg, lon0_deg, h0_m)
    x, y, z = np.tensordot(_rotation(lat0_deg, lon0_deg).T, d, axes=1)
    return ecef_to_geodetic(x + x0, y + y0, z + z0)
