"""PVForm-like PV power from measured irradiance (seed appendix A, section A.3.2).

The seed simulates each candidate site with the irradiance-to-DC and DC-to-AC algorithms of PVForm
(Menicucci 1986; Menicucci and Fernandez 1988), the model behind PVWatts: a DC power proportional
to plane-of-array irradiance with a linear temperature correction, an efficiency reduction at low
irradiance, and an inverter efficiency curve. Here the DC step is :func:`pvlib.pvsystem.pvwatts_dc`
(Dobos 2014) fed with an effective irradiance that carries PVForm's low-irradiance reduction, the
cell temperature is :func:`pvlib.temperature.sapm_cell`, and the inverter is
:func:`pvlib.inverter.pvwatts`. Like the seed, the default uses GHI as the plane-of-array
irradiance (horizontal modules); :func:`transpose_to_poa` optionally transposes GHI to a tilted
plane (Erbs decomposition, then a pvlib sky-diffuse model).

References
----------
Menicucci DF (1986). Photovoltaic array performance simulation models. Solar Cells 18, 383-392.
Menicucci DF, Fernandez JP (1988). User's manual for PVFORM. Sandia report SAND85-0376.
Marion B et al. (2001). PVWATTS version 1 technical reference, NREL (low-irradiance reduction
below 125 W m-2: ``P = P_stc * 0.008 G^2 / 1000`` with G in W m-2).
Dobos AP (2014). PVWatts version 5 manual, NREL/TP-6A20-62641, doi:10.2172/1158421.
Erbs DG, Klein SA, Duffie JA (1982). Solar Energy 28, 293-302, doi:10.1016/0038-092X(82)90302-4.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pandas as pd

from skycast.errors import BadInputError

__all__ = ["low_irradiance_effective", "pvform_power", "transpose_to_poa"]


def low_irradiance_effective(
    poa_w_m2: np.ndarray, *, threshold_w_m2: float = 125.0
) -> np.ndarray:
    """Effective irradiance with PVForm's reduced efficiency below a threshold.

    PVForm (and PVWatts version 1) scale DC power with ``G / 1000`` above 125 W m-2 and with
    ``0.008 G^2 / 1000`` below it, i.e. efficiency falls linearly to zero at zero irradiance and
    the curve is continuous at the threshold (``0.008 = 1 / 125``). This function returns the
    irradiance ``G_eff`` that gives that power through the linear PVWatts DC model:
    ``G_eff = G`` for ``G > threshold`` and ``G^2 / threshold`` otherwise.

    Parameters
    ----------
    poa_w_m2 : array
        Plane-of-array irradiance [W m-2]; negative values (night-time pyranometer offsets) are
        taken as zero, NaN stays NaN.
    threshold_w_m2 : float
        Irradiance below which efficiency is reduced [W m-2] (125 in PVForm).

    Returns
    -------
    array
        Effective irradiance [W m-2].
    """
    if threshold_w_m2 <= 0:
        raise BadInputError("threshold_w_m2", f"must be positive, got {threshold_w_m2}")
    g = np.clip(np.asarray(poa_w_m2, dtype=float), 0.0, None)
    return np.where(g > threshold_w_m2, g, g * g / threshold_w_m2)


def pvform_power(
    poa_w_m2: np.ndarray,
    *,
    capacity_w: float,
    dc_ac_ratio: float = 1.0,
    gamma_pdc_per_c: float = -0.005,
    low_irradiance_threshold_w_m2: float = 125.0,
    temp_air_c: float | np.ndarray = 20.0,
    wind_speed_m_s: float | np.ndarray = 1.0,
    eta_inv_nom: float = 0.96,
    eta_inv_ref: float = 0.9637,
) -> np.ndarray:
    """AC power of a PV system from plane-of-array irradiance (PVForm-like, section A.3.2).

    Parameters
    ----------
    poa_w_m2 : array (n_time, ...)
        Plane-of-array (or, as in the seed, global horizontal) irradiance [W m-2].
    capacity_w : float
        AC nameplate of the system [W]; the inverter's AC limit.
    dc_ac_ratio : float
        DC rating at 1000 W m-2 and 25 C over the AC nameplate.
    gamma_pdc_per_c : float
        Temperature coefficient of DC power [1/C] (PVForm: -0.004 to -0.005).
    low_irradiance_threshold_w_m2 : float
        See :func:`low_irradiance_effective`.
    temp_air_c, wind_speed_m_s : float or array broadcastable to ``poa_w_m2``
        Ambient temperature [C] and wind speed [m s-1] for the SAPM cell temperature
        (open rack, glass/polymer).
    eta_inv_nom, eta_inv_ref : float
        PVWatts inverter nominal and reference efficiencies.

    Returns
    -------
    array, same shape as ``poa_w_m2``
        AC power [W], between 0 and ``capacity_w``; NaN where the irradiance is NaN.
    """
    import pvlib

    if capacity_w <= 0 or dc_ac_ratio <= 0:
        raise BadInputError("capacity_w", "capacity and DC/AC ratio must be positive")
    g = np.asarray(poa_w_m2, dtype=float)
    g_pos = np.clip(g, 0.0, None)
    params = pvlib.temperature.TEMPERATURE_MODEL_PARAMETERS["sapm"]["open_rack_glass_polymer"]
    t_cell = pvlib.temperature.sapm_cell(g_pos, temp_air_c, wind_speed_m_s, **params)
    g_eff = low_irradiance_effective(g, threshold_w_m2=low_irradiance_threshold_w_m2)
    pdc0 = capacity_w * dc_ac_ratio
    pdc = pvlib.pvsystem.pvwatts_dc(g_eff, t_cell, pdc0, gamma_pdc_per_c)
    # inverter: its DC input limit is the AC nameplate over the nominal efficiency
    pac = pvlib.inverter.pvwatts(pdc, capacity_w / eta_inv_nom, eta_inv_nom=eta_inv_nom,
                                 eta_inv_ref=eta_inv_ref)
    pac = np.asarray(pac, dtype=float)
    pac = np.clip(pac, 0.0, capacity_w)
    return np.where(np.isfinite(g), pac, np.nan)


def transpose_to_poa(
    ghi_w_m2: np.ndarray,
    time: pd.DatetimeIndex,
    *,
    latitude: float,
    longitude: float,
    altitude: float = 0.0,
    tilt_deg: float,
    azimuth_deg: float,
    model: Literal["isotropic", "haydavies", "perez"] = "haydavies",
    albedo: float = 0.2,
) -> np.ndarray:
    """Transpose measured GHI to plane-of-array irradiance (optional step of section A.3.2).

    GHI is split into beam and diffuse with the Erbs model, then transposed with
    :func:`pvlib.irradiance.get_total_irradiance`.

    Parameters
    ----------
    ghi_w_m2 : array (n_time,) or (n_time, n_sites)
        Global horizontal irradiance [W m-2].
    time : DatetimeIndex (n_time,), tz-aware UTC
    latitude, longitude, altitude : float
        Site position [deg north, deg east, m].
    tilt_deg, azimuth_deg : float
        Module tilt from horizontal and azimuth clockwise from north [deg].
    model : str
        Sky-diffuse model name of pvlib.
    albedo : float
        Ground reflectance.

    Returns
    -------
    array, same shape as ``ghi_w_m2``
        Plane-of-array global irradiance [W m-2]; zero with the sun below the horizon.
    """
    import pvlib

    time = pd.DatetimeIndex(time)
    if time.tz is None:
        raise BadInputError("time", "times must be timezone-aware (UTC)")
    ghi = np.asarray(ghi_w_m2, dtype=float)
    two_d = ghi.ndim == 2
    g2 = ghi if two_d else ghi[:, None]
    from skycast.camera.solar import sun_position

    zen, azi = sun_position(time, latitude, longitude, altitude)
    dni_extra = pvlib.irradiance.get_extra_radiation(time).to_numpy()
    airmass = pvlib.atmosphere.get_relative_airmass(zen)
    out = np.empty_like(g2)
    for j in range(g2.shape[1]):
        g = np.clip(g2[:, j], 0.0, None)
        erbs = pvlib.irradiance.erbs(g, zen, time)
        kw = {}
        if model in ("haydavies", "perez"):
            kw["dni_extra"] = dni_extra
        if model == "perez":
            kw["airmass"] = airmass
        tot = pvlib.irradiance.get_total_irradiance(
            tilt_deg, azimuth_deg, zen, azi, np.asarray(erbs["dni"]), g,
            np.asarray(erbs["dhi"]), albedo=albedo, model=model, **kw)
        poa = np.asarray(tot["poa_global"], dtype=float)
        poa = np.where(zen < 90, np.nan_to_num(poa, nan=0.0), 0.0)
        out[:, j] = np.where(np.isfinite(g2[:, j]), poa, np.nan)
    return out if two_d else out[:, 0]
