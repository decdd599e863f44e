"""Clear-sky radiance, colour (red-blue ratio) and cloud radiance for the twin.

Angles are in degrees at the boundary; radiance in W m-2 sr-1 of broadband (camera-equivalent)
light per colour channel, scaled so that (R + G + B) / 3 is the broadband radiance.

- Luminance pattern: the CIE standard general sky (ISO 15469:2004 / CIE S 011/E:2003),
  ``L / L_z = f(chi) phi(Z) / (f(Z_s) phi(0))`` with gradation ``phi(Z) = 1 + a exp(b / cos Z)``
  and indicatrix ``f(chi) = 1 + c (exp(d chi) - exp(d pi / 2)) + e cos^2 chi``, scaled so that
  the sky's diffuse horizontal irradiance equals the clear-sky DHI (pvlib Ineichen-Perez).
- Colour: the clear-sky red-blue ratio (RBR) is about 0.5 away from sun and horizon, rising
  toward the horizon with relative airmass and toward the sun within about 35 deg (forward
  scattering by aerosol), and higher everywhere with more haze -- the shape of the clear-sky
  library of seed figures 4.4 and 4.7 (section 4.2.2; USI RBR spans about 0.4-1.2, sec. 2.5.7).
- Aerial perspective: the light of a cloud at height h reaches the camera through the air below
  it, which dims and reddens it and adds the path radiance of that air
  (:func:`path_to_height`): distant clouds near the horizon fade into the white horizon sky
  (seed section 4.2.2: the horizon appears white; their contrast is what a pixel can show).
- Clouds: grey-white (RBR near 1, section 4.2.1); radiance of the base seen from below is the
  diffusely transmitted light for thick cloud (thick bases darker) and singly scattered
  sunlight and skylight for thin cloud (Henyey-Greenstein phase function: thin veils and
  sunlit edges glow near the sun, and are faint and bluish away from it).

References
----------
CIE (2003), Spatial distribution of daylight - CIE standard general sky, CIE S 011/E:2003.
Kasten, F. and Young, A. T. (1989), Revised optical air mass tables and approximation formula,
Appl. Opt. 28, 4735-4738, doi:10.1364/AO.28.004735.
Bodhaine, B. A., Wood, N. B., Dutton, E. G. and Slusser, J. R. (1999), On Rayleigh optical
depth calculations, J. Atmos. Oceanic Technol. 16, 1854-1861,
doi:10.1175/1520-0426(1999)016<1854:ORODC>2.0.CO;2.
Henyey, L. G. and Greenstein, J. L. (1941), Diffuse radiation in the galaxy, Astrophys. J. 93,
70-83, doi:10.1086/144246.
"""

from __future__ import annotations

import numpy as np

from skycast.geometry.rays import scattering_angle_deg
from skycast.twin.clouds import cloud_transmissivity

__all__ = [
    "CIE_SKY_TYPES",
    "scattering_angle_deg",
    "cie_relative_luminance",
    "clear_sky_rbr",
    "rgb_from_rbr",
    "clear_sky_radiance",
    "aureole_radiance",
    "cloud_radiance",
    "path_to_height",
    "SUN_RADIUS_DEG",
]

SUN_RADIUS_DEG = 0.2666
"""Angular radius of the solar disc [deg]."""

CIE_SKY_TYPES: dict[int, tuple[float, float, float, float, float]] = {
    1: (4.0, -0.7, 0.0, -1.0, 0.0),  # overcast, steep gradation, azimuthal uniformity
    12: (-1.0, -0.32, 10.0, -3.0, 0.45),  # CIE standard clear sky, low luminance turbidity
    13: (-1.0, -0.32, 16.0, -3.0, 0.30),  # CIE standard clear sky, polluted atmosphere
}
"""(a, b, c, d, e) of the CIE standard general sky types used here (ISO 15469 table 1)."""


def _cie_params(sky_type: int | float) -> tuple[float, float, float, float, float]:
    """Parameters of a CIE type; a float in [12, 13] blends types 12 and 13 linearly."""
    if sky_type in CIE_SKY_TYPES:
        return CIE_SKY_TYPES[int(sky_type)]
    if 12.0 <= float(sky_type) <= 13.0:
        w = float(sky_type) - 12.0
        p12, p13 = np.array(CIE_SKY_TYPES[12]), np.array(CIE_SKY_TYPES[13])
        return tuple((1 - w) * p12 + w * p13)
    raise ValueError(f"sky_type {sky_type!r}: use 1, 12, 13 or a blend in [12, 13]")


def cie_relative_luminance(zenith_deg, chi_deg, sun_zenith_deg, *, sky_type: float = 12):
    """Luminance relative to the zenith, ``L / L_z``, of a CIE standard general sky.

    Parameters
    ----------
    zenith_deg : array_like
        Zenith angle Z of the sky element [deg], below 90.
    chi_deg : array_like
        Scattering angle chi between element and sun [deg].
    sun_zenith_deg : float
        Solar zenith angle Z_s [deg].
    sky_type : {1, 12, 13} or float in [12, 13]
        CIE type (ISO 15469); a float blends types 12 and 13.

    Returns
    -------
    ndarray
        ``f(chi) phi(Z) / (f(Z_s) phi(0))`` [1].
    """
    a, b, c, d, e = _cie_params(sky_type)
    z = np.radians(np.minimum(np.asarray(zenith_deg, dtype=np.float64), 89.9))
    chi = np.radians(chi_deg)
    zs = np.radians(sun_zenith_deg)

    def phi(zz):
        return 1.0 + a * np.exp(b / np.cos(zz))

    def f(x):
        return 1.0 + c * (np.exp(d * x) - np.exp(d * np.pi / 2)) + e * np.cos(x) ** 2

    return f(chi) * phi(z) / (f(zs) * phi(0.0))


def _airmass(zenith_deg):
    """Relative optical airmass (Kasten and Young 1989)."""
    z = np.minimum(np.asarray(zenith_deg, dtype=np.float64), 90.0)
    return 1.0 / (np.cos(np.radians(z)) + 0.50572 * (96.07995 - z) ** -1.6364)


CHANNEL_WAVELENGTH_UM = np.array([0.60, 0.54, 0.46])
"""Effective wavelengths of the R, G, B channels [um]."""
RAYLEIGH_SCALE_HEIGHT_M = 8400.0
AEROSOL_SCALE_HEIGHT_M = 1500.0
"""Scale heights of the molecular and aerosol extinction [m] (boundary-layer aerosol)."""
ANGSTROM_EXPONENT = 1.3


def aerosol_optical_depth_550(haze: float) -> float:
    """Aerosol optical depth at 550 nm of the twin's haze level: ``0.05 + 0.4 h`` (0.05 on a
    clean day, 0.45 at h = 1) [1]."""
    return 0.05 + 0.4 * float(haze)


def path_to_height(height_m, zenith_deg, *, haze: float = 0.2):
    """Transmittance and path-radiance share of the air between the camera and a height.

    Per channel c (wavelengths :data:`CHANNEL_WAVELENGTH_UM`), the vertical optical depth below
    ``height_m`` is ``tau_c(h) = tau_R,c (1 - e^(-h / 8.4 km)) + tau_a,c (1 - e^(-h / 1.5 km))``
    with the Rayleigh optical depth ``tau_R = 0.0088 lambda^-4.05`` (Bodhaine et al. 1999;
    lambda in um) and the aerosol optical depth ``tau_a = AOD_550 (lambda / 0.55)^-1.3``
    (:func:`aerosol_optical_depth_550`); along the ray it is multiplied by the relative airmass
    m (Kasten and Young 1989). The transmittance is ``T = e^(-m tau_c(h))`` and the share of the
    clear sky's radiance that is scattered below the height is
    ``f = (1 - T) / (1 - e^(-m tau_c(inf)))`` (path radiance proportional to the extinction met,
    single-scattering approximation).

    Parameters
    ----------
    height_m : array_like
        Height of the cloud above the camera [m] (>= 0), shape (n,) or scalar.
    zenith_deg : array_like
        Zenith angle of the ray [deg], shape (n,).
    haze : float
        Twin haze level 0..1.

    Returns
    -------
    T, f : ndarray (n, 3) float32 [1]
    """
    lam = CHANNEL_WAVELENGTH_UM
    tau_r = 0.0088 * lam ** -4.05
    tau_a = aerosol_optical_depth_550(haze) * (lam / 0.55) ** -ANGSTROM_EXPONENT
    h = np.maximum(np.asarray(height_m, dtype=np.float64), 0.0)[..., None]
    tau_h = (tau_r * (1.0 - np.exp(-h / RAYLEIGH_SCALE_HEIGHT_M))
             + tau_a * (1.0 - np.exp(-h / AEROSOL_SCALE_HEIGHT_M)))
    m = _airmass(np.asarray(zenith_deg, dtype=np.float64))[..., None]
    t = np.exp(-m * tau_h)
    t_inf = np.exp(-m * (tau_r + tau_a))
    f = (1.0 - t) / np.maximum(1.0 - t_inf, 1e-9)
    return t.astype(np.float32), np.clip(f, 0.0, 1.0).astype(np.float32)


def clear_sky_rbr(zenith_deg, chi_deg, *, haze: float = 0.2) -> np.ndarray:
    """Clear-sky red-blue ratio versus pixel zenith and scattering angle (seed fig. 4.4/4.7).

    ``RBR = 0.50 + 0.22 h + 0.35 (1 - exp(-(m - 1) / 4)) + (0.35 + 0.25 h) exp(-chi / 12 deg)``,
    capped at 1.2, with m the relative airmass and h the haze level in [0, 1]: 0.5 away from sun
    and horizon on a clean day, about 0.8 at the horizon and 0.85-1.1 next to the sun.
    """
    m = _airmass(zenith_deg)
    r = (
        0.50
        + 0.22 * haze
        + 0.35 * (1.0 - np.exp(-(m - 1.0) / 4.0))
        + (0.35 + 0.25 * haze) * np.exp(-np.asarray(chi_deg) / 12.0)
    )
    return np.minimum(r, 1.2)


def rgb_from_rbr(radiance, rbr) -> np.ndarray:
    """Split broadband radiance into (R, G, B) with R / B = rbr and G / B = sqrt(rbr).

    Returns an array of shape ``radiance.shape + (3,)`` whose channel mean is ``radiance``.
    """
    radiance = np.asarray(radiance, dtype=np.float32)
    rbr = np.asarray(rbr, dtype=np.float32)
    g = np.sqrt(rbr)
    b = 3.0 * radiance / (1.0 + g + rbr)
    return np.stack([rbr * b, g * b, b], axis=-1).astype(np.float32)


_NORM_Z, _NORM_A = np.meshgrid(np.linspace(0.25, 89.75, 180), np.linspace(0.5, 359.5, 360),
                               indexing="ij")


def _dhi_norm(sun_zenith_deg, sky_type) -> float:
    """Integral of (L / L_z) cos Z dOmega over the hemisphere [sr] (numerical, 0.5 x 1 deg)."""
    chi = scattering_angle_deg(_NORM_Z, _NORM_A, sun_zenith_deg, 0.0)
    rel = cie_relative_luminance(_NORM_Z, chi, sun_zenith_deg, sky_type=sky_type)
    z = np.radians(_NORM_Z)
    d_omega = np.sin(z) * np.radians(0.5) * np.radians(1.0)
    return float(np.sum(rel * np.cos(z) * d_omega))


def clear_sky_radiance(zenith_deg, azimuth_deg, sun_zenith_deg, sun_azimuth_deg, dhi_w_m2, *,
                       haze: float = 0.2, sky_type: float | None = None):
    """Clear-sky (R, G, B) radiance of sky elements [W m-2 sr-1].

    The CIE pattern is scaled so that its diffuse horizontal irradiance equals ``dhi_w_m2``.

    Parameters
    ----------
    zenith_deg, azimuth_deg : ndarray
        Directions of the sky elements [deg], any shape (NaN allowed: returns NaN).
    sun_zenith_deg, sun_azimuth_deg : float
        Sun position [deg].
    dhi_w_m2 : float
        Clear-sky diffuse horizontal irradiance [W m-2].
    haze : float
        0 clean .. 1 hazy; raises RBR and blends CIE type 12 toward 13.
    sky_type : float, optional
        CIE type; default ``12 + haze``.

    Returns
    -------
    rgb : ndarray, shape (..., 3), float32
    chi : ndarray, scattering angle [deg]
    """
    st = 12.0 + haze if sky_type is None else sky_type
    chi = scattering_angle_deg(zenith_deg, azimuth_deg, sun_zenith_deg, sun_azimuth_deg)
    rel = cie_relative_luminance(zenith_deg, chi, sun_zenith_deg, sky_type=st)
    lz = dhi_w_m2 / _dhi_norm(sun_zenith_deg, st)
    rbr = clear_sky_rbr(zenith_deg, chi, haze=haze)
    return rgb_from_rbr(lz * rel, rbr), chi.astype(np.float32)


def aureole_radiance(chi_deg, dni_w_m2, *, haze: float = 0.2) -> np.ndarray:
    """Broadband radiance of the solar aureole outside the disc [W m-2 sr-1].

    ``L = DNI k / (chi^2 + chi_s^2)`` (chi in rad), the ~chi^-2 fall-off of Mie forward
    scattering, with ``k = 1e-3 (1 + 3 h)``: within 10 deg this holds 2-9 % of DNI.
    """
    chi = np.radians(np.asarray(chi_deg, dtype=np.float64))
    k = 1.0e-3 * (1.0 + 3.0 * haze)
    chis = np.radians(SUN_RADIUS_DEG)
    return (dni_w_m2 * k / (chi**2 + chis**2)).astype(np.float32)


def _hg(cos_chi, g):
    return (1.0 - g * g) / (4.0 * np.pi * (1.0 + g * g - 2.0 * g * cos_chi) ** 1.5)


MULTIPLE_SCATTERING_DEPTH = 3.0
"""Optical depth over which a cloud's light turns from single forward scattering to diffuse."""


def cloud_radiance(tau, chi_deg, ghi_clear_w_m2, dni_w_m2, *, dhi_w_m2: float | None = None,
                   rbr_cloud: float = 0.95, sky_rbr: float = 0.55,
                   asymmetry: float = 0.85) -> np.ndarray:
    """(R, G, B) source radiance of a cloud layer of optical depth ``tau`` seen from below.

    The layer is composited over the light behind it as ``L = L_behind e^(-tau/mu) +
    (1 - e^(-tau/mu)) S`` (:func:`skycast.twin.render.trace_radiance`); this returns S::

        S = m GHI_c T(tau) / pi  +  (1 - m) (DNI p_HG(chi) + DHI / pi),  m = 1 - e^(-tau/3)

    Thick cloud (m -> 1) is the Lambertian diffusely transmitted light
    (:func:`~skycast.twin.clouds.cloud_transmissivity`; thick bases darker), grey with
    ``rbr_cloud``. Thin cloud (m -> 0) is singly scattered light: direct sunlight with the
    Henyey-Greenstein phase function (white, strongly forward: a veil glows near the sun and is
    faint away from it) plus scattered skylight (``sky_rbr``, blue), so that a thin veil
    brightens and whitens the sky behind it in proportion to its optical depth, and its RBR
    lies between the clear sky's and thick cloud's (section 4.2.2: RBR rises with optical depth
    up to about 5).

    Parameters
    ----------
    tau : array_like
        Optical depth of the layer along the pixel's ray (vertical, footprint-averaged).
    chi_deg : array_like
        Scattering angle to the sun [deg].
    ghi_clear_w_m2, dni_w_m2 : float or array_like
        Global and direct irradiance reaching the layer [W m-2].
    dhi_w_m2 : float or array_like, optional
        Diffuse irradiance reaching the layer [W m-2]; default ``ghi - dni`` bounded at 0.

    Returns
    -------
    ndarray, shape tau.shape + (3,), float32
    """
    tau = np.asarray(tau, dtype=np.float32)
    m = 1.0 - np.exp(-tau / np.float32(MULTIPLE_SCATTERING_DEPTH))
    if dhi_w_m2 is None:
        dhi_w_m2 = np.maximum(np.asarray(ghi_clear_w_m2) - np.asarray(dni_w_m2) * 0.8, 0.0)
    diffuse = m * ghi_clear_w_m2 * cloud_transmissivity(tau, asymmetry=asymmetry) / np.pi
    cchi = np.cos(np.radians(chi_deg))
    forward = (1.0 - m) * dni_w_m2 * _hg(cchi, asymmetry)
    skylight = (1.0 - m) * np.asarray(dhi_w_m2, dtype=np.float32) / np.pi
    rgb = rgb_from_rbr(diffuse, np.float32(rbr_cloud))
    rgb += rgb_from_rbr(skylight * np.ones_like(tau), np.float32(sky_rbr))
    rgb += np.asarray(forward, dtype=np.float32)[..., None]
    return rgb
