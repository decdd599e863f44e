"""Ground truth at stations, plants and ceilometers: ray-traced cloud shadows.

A cloud layer at base height H above the origin shades the ground point x_g (height h) where the
sun ray through x_g meets the layer (seed eq. 6.2):

    x_s = x_g + (H - h) tan(theta_s) (sin phi_s, cos phi_s).

The clear-sky index follows from the optical depth tau met by the sun ray: the direct beam is
attenuated as exp(-tau / mu_0) and the rest of the light is diffusely transmitted with
T(tau) (:func:`skycast.twin.clouds.cloud_transmissivity`):

    kt = b exp(-tau / mu_0) + (1 - b exp(-tau / mu_0)) T(tau),   b = DNI_c cos theta_s / GHI_c,

times a cloud enhancement ``1 + (E c_3 + E_b c_30) exp(-tau / mu_0)`` where c_3 and c_30 are
the cloud fractions on rings 3 deg and 30 deg around the sun ray: light scattered off cloud
sides next to the sun reaches a sunlit point (kt up to about 1.3 near edges), and a broken field
brightens the diffuse sky a little (the clear peak of seed figure 6.9 sits near 1.05; Luoma et
al. 2012).

References
----------
Luoma, J., Kleissl, J. and Murray, K. (2012), Optimal inverter sizing considering cloud
enhancement, Solar Energy 86, 421-429, doi:10.1016/j.solener.2011.10.012.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.geometry.rays import sun_ray_layer_points
from skycast.twin.clouds import LayerSnapshot, cloud_transmissivity
from skycast.twin.scene import TwinPlant
from skycast.twin.world import SkyState

__all__ = [
    "shadow_points",
    "sun_ray_optical_depth",
    "clear_sky_index",
    "ground_irradiance",
    "ground_irradiance_arrays",
    "polygon_samples",
    "plant_power_w",
    "ceilometer_base_m",
]

EDGE_RING_DEG = 3.0
BROAD_RING_DEG = 30.0


def shadow_points(ground_enu_m, base_height_m: float, sun_zenith_deg: float,
                  sun_azimuth_deg: float) -> np.ndarray:
    """Where the sun ray through ground points meets a layer at ``base_height_m`` (eq. 6.2).

    Parameters
    ----------
    ground_enu_m : array_like, shape (N, 3) or (N, 2)
        Ground points (east, north[, up]) [m]; a missing up is 0.
    base_height_m : float
        Layer base above the origin [m].
    sun_zenith_deg, sun_azimuth_deg : float
        Sun position [deg].

    Returns
    -------
    ndarray, shape (N, 2)
        (east, north) of the intersection [m].
    """
    g = np.atleast_2d(np.asarray(ground_enu_m, dtype=np.float64))
    e, n = sun_ray_layer_points(g, base_height_m, min(sun_zenith_deg, 89.0), sun_azimuth_deg)
    return np.column_stack([e, n])


def sun_ray_optical_depth(ground_enu_m, layers: tuple[LayerSnapshot, ...], sun_zenith_deg: float,
                          sun_azimuth_deg: float) -> np.ndarray:
    """Vertical optical depth summed over the layers the sun ray of each ground point crosses."""
    g = np.atleast_2d(np.asarray(ground_enu_m, dtype=np.float64))
    tau = np.zeros(len(g), dtype=np.float64)
    for snap in layers:
        xs = shadow_points(g, snap.layer.base_height_m, sun_zenith_deg, sun_azimuth_deg)
        tau += snap.sample(xs[:, 0], xs[:, 1])
    return tau


def _ring_cloud_fraction(g, layers, sun_zenith_deg, sun_azimuth_deg, ring_deg, n=16
                         ) -> np.ndarray:
    """Cloud fraction (tau > 0) on a ring ``ring_deg`` around each point's sun ray."""
    frac = np.zeros(len(g))
    if not layers:
        return frac
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    for snap in layers:
        xs = shadow_points(g, snap.layer.base_height_m, sun_zenith_deg, sun_azimuth_deg)
        up = g[:, 2] if g.shape[1] > 2 else 0.0
        slant = (snap.layer.base_height_m - up) / np.cos(np.radians(min(sun_zenith_deg, 85.0)))
        r = np.asarray(slant * np.tan(np.radians(ring_deg)))[..., None]
        e = xs[:, 0:1] + r * np.cos(ang)[None, :]
        nn = xs[:, 1:2] + r * np.sin(ang)[None, :]
        cloudy = snap.sample(e, nn) > 0
        frac = np.maximum(frac, cloudy.mean(axis=1))
    return frac


def clear_sky_index(tau_sun, sun_zenith_deg: float, beam_fraction: float, *,
                    edge_cloud_fraction=0.0, broad_cloud_fraction=0.0,
                    enhancement: float = 0.25, broad_enhancement: float = 0.06) -> np.ndarray:
    """Clear-sky index kt from the sun ray's optical depth (module docstring) [1].

    Parameters
    ----------
    tau_sun : array_like
        Vertical optical depth met by the sun ray.
    sun_zenith_deg : float
    beam_fraction : float
        DNI_c cos(theta_s) / GHI_c of the clear sky.
    edge_cloud_fraction, broad_cloud_fraction : array_like
        Cloud fractions c_3, c_30 on rings 3 and 30 deg around the sun ray (0: no enhancement).
    enhancement, broad_enhancement : float
        E and E_b, the relative enhancement of a sunlit point fully ringed by cloud.
    """
    mu0 = max(np.cos(np.radians(sun_zenith_deg)), 0.02)
    direct = np.exp(-np.asarray(tau_sun, dtype=np.float64) / mu0)
    b = beam_fraction * direct
    kt = b + (1.0 - b) * cloud_transmissivity(tau_sun)
    c3 = np.asarray(edge_cloud_fraction, dtype=np.float64)
    c30 = np.asarray(broad_cloud_fraction, dtype=np.float64)
    return kt * (1.0 + (enhancement * c3 + broad_enhancement * c30) * direct)


def ground_irradiance(ground_enu_m, state: SkyState, *, enhancement: float = 0.25) -> pd.DataFrame:
    """True GHI, DNI, DHI [W m-2] and clear-sky index at ground points for one instant.

    Returns
    -------
    DataFrame with columns ghi, dni, dhi, kt, tau_sun (one row per point).
    """
    return pd.DataFrame(ground_irradiance_arrays(ground_enu_m, state, enhancement=enhancement))


def ground_irradiance_arrays(ground_enu_m, state: SkyState, *, enhancement: float = 0.25
                             ) -> dict[str, np.ndarray]:
    """:func:`ground_irradiance` as a dict of arrays (the same columns, no DataFrame: the
    twin's sensor records call it at every time)."""
    g = np.atleast_2d(np.asarray(ground_enu_m, dtype=np.float64))
    if not state.sun_up or state.ghi <= 0:
        z = np.zeros(len(g))
        return {"ghi": z, "dni": z, "dhi": z, "kt": np.full(len(g), np.nan), "tau_sun": z}
    tau = sun_ray_optical_depth(g, state.layers, state.sun_zenith_deg, state.sun_azimuth_deg)
    sz, sa = state.sun_zenith_deg, state.sun_azimuth_deg
    c3 = _ring_cloud_fraction(g, state.layers, sz, sa, EDGE_RING_DEG)
    c30 = _ring_cloud_fraction(g, state.layers, sz, sa, BROAD_RING_DEG)
    mu0 = max(np.cos(np.radians(state.sun_zenith_deg)), 0.02)
    beam = state.dni * mu0 / state.ghi
    kt = clear_sky_index(tau, state.sun_zenith_deg, min(beam, 1.0), edge_cloud_fraction=c3,
                         broad_cloud_fraction=c30, enhancement=enhancement)
    ghi = kt * state.ghi
    dni = state.dni * np.exp(-tau / mu0)
    dhi = np.maximum(ghi - dni * mu0, 0.0)
    return {"ghi": ghi, "dni": dni, "dhi": dhi, "kt": kt, "tau_sun": tau}


def polygon_samples(vertices_enu_m, spacing_m: float) -> np.ndarray:
    """Regular sample points (east, north) [m] inside a polygon (even-odd rule), at least one."""
    v = np.asarray(vertices_enu_m, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    xs = np.arange(lo[0] + spacing_m / 2, hi[0], spacing_m)
    ys = np.arange(lo[1] + spacing_m / 2, hi[1], spacing_m)
    px, py = np.meshgrid(xs, ys)
    px, py = px.ravel(), py.ravel()
    inside = np.zeros(px.shape, dtype=bool)
    x1, y1 = v[:, 0], v[:, 1]
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    for a, b, c, d in zip(x1, y1, x2, y2, strict=True):
        cond = (b > py) != (d > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = a + (py - b) * (c - a) / (d - b)
        inside ^= cond & (px < xint)
    pts = np.column_stack([px[inside], py[inside]])
    if len(pts) == 0:
        pts = v.mean(axis=0, keepdims=True)
    return pts


def plant_power_w(plant: TwinPlant, state: SkyState, *, samples: np.ndarray | None = None,
                  enhancement: float = 0.25) -> float:
    """AC power of a PV plant [W]: plane-of-array irradiance averaged over the polygon.

    POA per sample from the shadowed GHI/DNI/DHI with the isotropic sky model
    (``pvlib.irradiance.get_total_irradiance``), then ``P = capacity POA / 1000 W m-2 derate``,
    clipped at the capacity.
    """
    import pvlib

    if not state.sun_up:
        return 0.0
    pts = polygon_samples(plant.vertices_enu_m, plant.sample_spacing_m) if samples is None \
        else samples
    g = np.column_stack([pts, np.full(len(pts), plant.altitude_m)])
    irr = ground_irradiance_arrays(g, state, enhancement=enhancement)
    poa = pvlib.irradiance.get_total_irradiance(
        plant.tilt_deg, plant.azimuth_deg, state.sun_zenith_deg, state.sun_azimuth_deg,
        irr["dni"], irr["ghi"], irr["dhi"],
        albedo=0.2, model="isotropic",
    )["poa_global"]
    p = plant.capacity_w * float(np.mean(poa)) / 1000.0 * plant.derate
    return float(np.clip(p, 0.0, plant.capacity_w))


def ceilometer_base_m(position_enu_m, layers: tuple[LayerSnapshot, ...]) -> float:
    """Lowest cloud base straight above a point (height above the origin) [m]; NaN when clear."""
    e, n = float(position_enu_m[0]), float(position_enu_m[1])
    for snap in sorted(layers, key=lambda s: s.layer.base_height_m):
        if snap.sample(np.array([e]), np.array([n]))[0] > 0:
            return float(snap.layer.base_height_m)
    return float("nan")
