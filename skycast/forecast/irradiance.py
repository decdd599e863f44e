"""From shadow fractions to clear-sky index, GHI, plane-of-array irradiance and power
(seed sections 6.2, 6.4 and 7.3.3).

"The characteristic transmissivities are then weighted by the corresponding ground coverage
fractions ... to determine an average sky transmissivity for the set of coordinates. The
average sky transmissivity is then converted to either power or irradiance" (section 6.2):

    kt = f_clear kt_clear + f_thin kt_thin + f_thick kt_thick + f_unknown kt_fill

with the fractions of a target's ground points whose sun ray meets clear sky, thin or thick
cloud, or nothing known (outside the view, the shadowband, advected in from beyond the map).
The characteristic values are the clear-sky index modes of the last two hours of measurements
(section 6.4, :mod:`skycast.forecast.kt_modes`). What the images do not show is filled with
``kt_fill``: in the seed the measured clear-sky index carried forward (persistence, section
7.3.4), by default here persistence relaxed toward the two-hour mean by the measured
autocorrelation at the horizon (:mod:`skycast.forecast.fill`): an unknown sky is neither clear
nor cloudy.

Thin cloud gets its own transmissivity (the thin mode when the density shows two cloud modes);
with a single cloud mode the thin transmissivity is the midpoint of the clear and the thick
mode (an a-priori choice: the seed gives no rule for trinary maps with one cloud mode).

GHI is ``kt GHI_clr`` (pvlib Ineichen-Perez, :class:`skycast.forecast.baselines.ClearSky`).
Plane-of-array irradiance: GHI split into beam and diffuse by the Boland et al. (2008) diffuse
fraction (the seed's choice, section 6.4) and transposed by pvlib; the seed's Muneer model is
not in pvlib, so the Hay-Davies model is the default (``isotropic`` and ``perez`` are
available). Power: pvlib's PVWatts DC model and inverter (Dobos 2014) of the target's nameplate
capacity; where the clear-sky index is that of power (``P / P_clr``, eq. 7.1a, a plant's own
measurements) the power forecast is ``kt P_clr`` with ``P_clr`` PVWatts at the clear-sky
plane-of-array irradiance.

References
----------
Urquhart, B. (2014), sections 6.2, 6.4, 7.3.3, eqs. 7.1a-b.
Boland, J., Ridley, B., Brown, B. (2008). Models of diffuse solar radiation. Renewable Energy
33(4), 575-584. doi:10.1016/j.renene.2007.04.012
Hay, J. E., Davies, J. A. (1980). Calculation of the solar radiation incident on an inclined
surface. Proc. First Canadian Solar Radiation Data Workshop, 59-72.
Dobos, A. P. (2014). PVWatts version 5 manual. NREL/TP-6A20-62641. doi:10.2172/1158421
Holmgren, W. F., Hansen, C. W., Mikofski, M. A. (2018). pvlib python. JOSS 3(29), 884.
doi:10.21105/joss.00884
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError
from skycast.forecast.kt_modes import KtModes

__all__ = ["Transmissivities", "transmissivities", "kt_from_fractions", "plane_of_array",
           "pvwatts_power", "TRANSPOSITION_MODELS"]

TRANSPOSITION_MODELS = ("haydavies", "isotropic", "perez")


class Transmissivities(tuple):
    """(clear, thin, thick) characteristic clear-sky indices [-]."""

    __slots__ = ()

    def __new__(cls, clear: float, thin: float, thick: float):
        return super().__new__(cls, (float(clear), float(thin), float(thick)))

    clear = property(lambda self: self[0])
    thin = property(lambda self: self[1])
    thick = property(lambda self: self[2])


def transmissivities(modes: KtModes) -> Transmissivities:
    """Clear, thin and thick transmissivities of a window's kt modes (module docstring)."""
    clear, thick = modes.clear_kt, modes.thick_kt
    two_modes = modes.thin_kt != modes.thick_kt
    thin = modes.thin_kt if two_modes else 0.5 * (clear + thick)
    return Transmissivities(clear, thin, thick)


def kt_from_fractions(fractions: np.ndarray, trans, fill_kt) -> np.ndarray:
    """Fraction-weighted clear-sky index (module docstring).

    Parameters
    ----------
    fractions : ndarray (..., T, 4)
        Clear, thin, thick, unknown fractions of each target (rows sum to 1).
    trans : Transmissivities or array_like (..., 3)
        (clear, thin, thick) clear-sky indices, broadcast over the leading axes.
    fill_kt : float or array_like (..., T)
        Clear-sky index for the unknown share (:mod:`skycast.forecast.fill`); NaN makes the
        forecast NaN where anything is unknown.

    Returns
    -------
    ndarray (..., T)
    """
    f = np.asarray(fractions, dtype=np.float64)
    if f.shape[-1] != 4:
        raise BadInputError("shadow fractions", f"last axis must hold 4 fractions, got {f.shape}")
    tr = np.asarray(trans, dtype=np.float64)
    fill = np.asarray(fill_kt, dtype=np.float64)
    known = f[..., 0] * tr[..., None, 0] + f[..., 1] * tr[..., None, 1] + \
        f[..., 2] * tr[..., None, 2]
    with np.errstate(invalid="ignore"):
        unk = np.where(f[..., 3] > 0, f[..., 3] * fill, 0.0)
    return known + unk


def plane_of_array(ghi_wm2, sun_zenith_deg, sun_azimuth_deg, day_of_year, tilt_deg,
                   azimuth_deg, *, model: str = "haydavies", albedo: float = 0.2
                   ) -> np.ndarray:
    """Plane-of-array global irradiance [W m-2] from GHI (Boland diffuse fraction + pvlib).

    Parameters
    ----------
    ghi_wm2 : ndarray (q, T)
        GHI at the valid times (rows) of the targets (columns) [W m-2].
    sun_zenith_deg, sun_azimuth_deg, day_of_year : ndarray (q,)
        Sun at the valid times [deg], and the day of year (extraterrestrial irradiance).
    tilt_deg, azimuth_deg : ndarray (T,)
        Panel orientation [deg] (0 tilt: the POA is the GHI).
    model : {"haydavies", "isotropic", "perez"}
        pvlib sky-diffuse transposition model.
    albedo : float
        Ground reflectance [-].

    Returns
    -------
    ndarray (q, T)
        NaN where the GHI is NaN; GHI itself for horizontal targets.
    """
    import pvlib

    if model not in TRANSPOSITION_MODELS:
        raise BadInputError("transposition", f"unknown model {model!r}; use one of "
                            f"{', '.join(TRANSPOSITION_MODELS)}")
    g = np.asarray(ghi_wm2, dtype=np.float64)
    z = np.asarray(sun_zenith_deg, float)[:, None]
    a = np.asarray(sun_azimuth_deg, float)[:, None]
    doy = np.asarray(day_of_year, float)[:, None]
    tilt = np.asarray(tilt_deg, float)[None, :]
    paz = np.asarray(azimuth_deg, float)[None, :]
    out = g.copy()
    tilted = np.broadcast_to(tilt > 0, g.shape)
    if not tilted.any():
        return out
    gz = np.where(np.isfinite(g), np.maximum(g, 0.0), 0.0)
    dec = pvlib.irradiance.boland(gz, np.broadcast_to(z, g.shape), np.broadcast_to(doy, g.shape))
    dni = np.nan_to_num(np.asarray(dec["dni"], float))
    dhi = np.nan_to_num(np.asarray(dec["dhi"], float))
    dni_extra = np.asarray(pvlib.irradiance.get_extra_radiation(doy), float)
    kw = {"dni_extra": dni_extra, "albedo": albedo, "model": model}
    if model == "perez":
        kw["airmass"] = np.asarray(pvlib.atmosphere.get_relative_airmass(z), float)
    with np.errstate(invalid="ignore", divide="ignore"):
        poa = pvlib.irradiance.get_total_irradiance(tilt, paz, z, a, dni, gz, dhi, **kw)
    p = np.nan_to_num(np.asarray(poa["poa_global"], float), nan=0.0)
    out = np.where(tilted, p, g)
    return np.where(np.isfinite(g), out, np.nan)


def pvwatts_power(poa_wm2, capacity_w, *, temp_cell_c: float = 25.0,
                  gamma_pdc: float = -0.0035, eta_inv_nom: float = 0.96) -> np.ndarray:
    """AC power [W] by pvlib PVWatts (DC model and inverter) of nameplate ``capacity_w``.

    Parameters
    ----------
    poa_wm2 : ndarray (q, T)
        Plane-of-array irradiance [W m-2].
    capacity_w : ndarray (T,)
        DC nameplate capacity [W] at 1000 W m-2; NaN gives NaN power (no panels).
    temp_cell_c : float
        Cell temperature [deg C] (no temperature forecast: the reference 25 deg C by default).
    gamma_pdc : float
        Power temperature coefficient [1/deg C].
    eta_inv_nom : float
        Nominal inverter efficiency [-]; the inverter is sized at the DC capacity.
    """
    import pvlib

    poa = np.asarray(poa_wm2, dtype=np.float64)
    cap = np.asarray(capacity_w, float)[None, :]
    with np.errstate(invalid="ignore"):
        pdc = pvlib.pvsystem.pvwatts_dc(np.maximum(poa, 0.0), temp_cell_c, cap, gamma_pdc)
        ac = pvlib.inverter.pvwatts(pdc, cap, eta_inv_nom=eta_inv_nom)
    ac = np.asarray(ac, float)
    return np.where(np.isfinite(poa) & np.isfinite(cap), np.maximum(ac, 0.0), np.nan)
