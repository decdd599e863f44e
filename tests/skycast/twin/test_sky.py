"""Clear-sky radiance (CIE standard general sky, ISO 15469) and colour (seed fig. 4.4/4.7)."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.twin.sky import (
    _dhi_norm,
    cie_relative_luminance,
    clear_sky_radiance,
    clear_sky_rbr,
    cloud_radiance,
)


def test_cie_zenith_is_unity_and_overcast_gradation():
    for st in (1, 12, 13):
        assert cie_relative_luminance(0.0, 35.0, 35.0, sky_type=st) == pytest.approx(1.0)
    # CIE overcast (type 1): horizon about a third of the zenith (Moon and Spencer 1942)
    h = cie_relative_luminance(89.9, 60.0, 30.0, sky_type=1)
    assert h == pytest.approx(1.0 / (1.0 + 4.0 * np.exp(-0.7)), rel=0.02)


def test_cie_clear_sky_is_brightest_near_sun_darkest_opposite():
    zen = np.array([30.0, 30.0, 30.0])
    chi = np.array([5.0, 90.0, 0.0])
    l5, l90, _ = cie_relative_luminance(zen, chi, 30.0, sky_type=12)
    assert l5 > 5 * l90


def test_radiance_integrates_to_dhi():
    z, a = np.meshgrid(np.linspace(0.125, 89.875, 360), np.linspace(0.25, 359.75, 720),
                       indexing="ij")
    rgb, _ = clear_sky_radiance(z, a, 40.0, 170.0, 110.0, haze=0.2)
    lum = rgb.mean(axis=-1)
    zr = np.radians(z)
    dhi = np.sum(lum * np.cos(zr) * np.sin(zr)) * np.radians(0.25) * np.radians(0.5)
    assert dhi == pytest.approx(110.0, rel=0.01)
    assert _dhi_norm(40.0, 12.2) > 0


def test_rbr_shape_of_clear_sky_library():
    # away from sun and horizon about 0.5 (clean); rising toward horizon and sun; haze raises it
    base = clear_sky_rbr(20.0, 70.0, haze=0.0)
    assert base == pytest.approx(0.52, abs=0.04)
    assert clear_sky_rbr(80.0, 70.0, haze=0.0) > base + 0.15
    assert clear_sky_rbr(30.0, 3.0, haze=0.0) > base + 0.25
    assert clear_sky_rbr(20.0, 70.0, haze=0.8) > base + 0.1
    z, c = np.meshgrid(np.linspace(0, 89, 50), np.linspace(0, 180, 50))
    r = clear_sky_rbr(z, c, haze=1.0)
    assert r.min() >= 0.4 and r.max() <= 1.2  # USI span, seed section 2.5.7


def test_clouds_grey_bright_and_thick_bases_darker():
    ghi, dni = 900.0, 850.0
    veil, thin, thick = cloud_radiance(np.array([0.3, 2.0, 25.0]), 70.0, ghi, dni,
                                       dhi_w_m2=100.0)
    assert 0.9 < thick[0] / thick[2] < 1.01  # RBR near 1 (section 4.2.1)
    sky, _ = clear_sky_radiance(np.array([30.0]), np.array([0.0]), 30.0, 180.0, 100.0)
    sky_rbr = sky[0, 0] / sky[0, 2]
    # RBR rises with optical depth from the sky's toward thick cloud's (section 4.2.2)
    assert sky_rbr < veil[0] / veil[2] < thin[0] / thin[2] < thick[0] / thick[2]
    assert thick.mean() < thin.mean()  # thick bases darker
    assert thick.mean() > sky.mean()  # clouds brighter than the blue sky away from the sun
    # a thin veil glows near the sun and is faint away from it (forward scattering)
    near = cloud_radiance(np.array([0.3]), 5.0, ghi, dni, dhi_w_m2=100.0)[0]
    assert near.mean() > 20 * veil.mean()
