"""The per-image step (skycast.detect.frame) on synthetic skies with known classes, and the
shadowband's share of the sky against the seed (section 2.2.2)."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.camera.model import CameraModel
from skycast.detect.frame import (
    NIGHT_LEVEL,
    detect_frame,
    is_night,
    red_blue_ratio,
    shadowband_pixels,
)
from skycast.detect.interface import SolarGeometry, cloud_fraction
from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector

N = 161


def _camera():
    return CameraModel.simple(projection="equisolid", image_size=(N, N),
                              center_xy_px=(80.0, 80.0), radius_px=78.0)


def _sky_image(cloud_rows=slice(20, 60)):
    """An 8-bit sky: deep blue clear sky (R/B = 0.4) with a white cloud band (R/B = 1)."""
    img = np.zeros((N, N, 3), np.uint8)
    img[...] = (70, 120, 175)
    img[cloud_rows] = (200, 200, 200)
    return img


def test_red_blue_ratio_is_the_detection_definition():
    img = np.array([[[100, 0, 49], [0, 0, 0]]], np.uint8)
    np.testing.assert_allclose(red_blue_ratio(img), [[101 / 50, 1.0]], rtol=1e-6)
    lin = np.array([[[2e-3, 0.0, 1e-3], [np.nan, 0, 1.0]]], np.float32)
    r = red_blue_ratio(lin, encoding="linear")
    assert r[0, 0] == pytest.approx((2e-3 + 1e-6) / (1e-3 + 1e-6), rel=1e-5)
    assert np.isnan(r[0, 1])


def test_classes_fraction_ratio_and_maps_of_a_known_sky():
    model = _camera()
    zen, az = model.view_directions(N, N)
    sky = np.isfinite(zen) & (zen < 80)
    img = _sky_image()
    fr = detect_frame(img, encoding="display", sky=sky)
    assert not fr.night
    cloud_truth = np.zeros((N, N), bool)
    cloud_truth[20:60] = True
    got = (fr.classes == 1) | (fr.classes == 2)
    assert (fr.classes[~sky] == 255).all()
    assert np.mean(got[sky] == cloud_truth[sky]) > 0.99
    want = cloud_truth[sky].mean()
    assert fr.total_cloud_fraction == pytest.approx(want, abs=0.01)
    assert fr.cloud_fraction == cloud_fraction(fr.classes)
    assert np.isnan(fr.ratio[~sky]).all()
    assert fr.ratio[100, 80] == pytest.approx(71 / 176, rel=1e-6)
    # maps on the cloud layer: the classes by nearest cell, the ratio bilinear
    grid = CloudMapGrid.covering(1000.0, max_zenith_deg=75.0, n=64)
    proj = CloudMapProjector(model, 1000.0, grid, max_zenith_deg=75.0)
    fm = detect_frame(img, encoding="display", sky=sky, projector=proj)
    np.testing.assert_array_equal(fm.cloud_map, proj.to_map(fm.classes, nearest=True))
    np.testing.assert_array_equal(fm.ratio_map, proj.to_map(fm.ratio))


def test_missing_pixels_and_the_shadowband_are_left_out():
    model = _camera()
    zen, az = model.view_directions(N, N)
    sky = np.isfinite(zen) & (zen < 80)
    img = _sky_image().astype(np.float32) / 255.0
    img[100:105, 30:40] = np.nan
    geo = SolarGeometry(zen, az, 40.0, 135.0)
    fr = detect_frame(img, encoding="linear", sky=sky, geometry=geo, shadowband=True)
    band = shadowband_pixels(geo)
    assert not fr.sky_mask[100:105, 30:40].any()
    assert not (fr.sky_mask & band).any()
    assert (fr.classes[band] == 255).all()
    assert np.isnan(fr.ratio[band]).all()
    # without the flag the band is sky
    assert (detect_frame(img, encoding="linear", sky=sky, geometry=geo).sky_mask & band).any()


def test_the_shadowband_hides_about_14_percent_of_the_sky():
    """Seed section 2.2.2: the 14-deg band hides about 14 % of the sky below 80 deg. The
    equisolid lens is equal-area, so the pixel share is the solid-angle share."""
    model = CameraModel.simple(projection="equisolid", image_size=(801, 801),
                               center_xy_px=(400.0, 400.0), radius_px=398.0)
    zen, az = model.view_directions(801, 801)
    below = np.isfinite(zen) & (zen < 80)
    share = [shadowband_pixels(SolarGeometry(zen, az, 45.0, a))[below].mean()
             for a in (0.0, 90.0, 200.0)]
    assert np.allclose(share, 0.14, atol=0.02), share


def test_night_and_the_folder_sun():
    model = _camera()
    zen, _ = model.view_directions(N, N)
    sky = np.isfinite(zen) & (zen < 80)
    dark = (_sky_image() * 0.05).astype(np.uint8)
    assert is_night(dark, sky)
    assert not is_night(_sky_image(), sky)
    assert is_night(_sky_image(), np.zeros_like(sky))
    fr = detect_frame(dark, encoding="display", sky=sky, night_level=NIGHT_LEVEL)
    assert fr.night and (fr.classes == 255).all() and np.isnan(fr.total_cloud_fraction)
    # a saturated sun disc in a clear sky: found and left out of the sky mask in folder mode
    img = _sky_image(cloud_rows=slice(0, 0))
    yy, xx = np.mgrid[:N, :N]
    disc = (yy - 110) ** 2 + (xx - 60) ** 2 <= 16
    img[(yy - 110) ** 2 + (xx - 60) ** 2 <= 64] = (255, 255, 255)
    fs = detect_frame(img, encoding="display", sky=sky, sun_px_per_deg=78.0 / 90.0)
    assert fs.sun_xy_px is not None
    assert fs.sun_xy_px == pytest.approx((60.0, 110.0), abs=2.0)
    assert not fs.sky_mask[disc].any()


def test_near_sun_from_the_view_vectors_equals_the_scattering_angle_rule():
    from skycast.geometry.rays import ViewVectors

    model = _camera()
    zen, az = model.view_directions(N, N)
    vv = ViewVectors(zen, az)
    for sz, saz in ((20.0, 130.0), (0.3, 10.0), (75.0, 250.0), (89.0, 0.0)):
        geo = SolarGeometry(zen, az, sz, saz, None, view=vv)
        for deg in (2.5, 10.0, 45.0):
            with np.errstate(invalid="ignore"):
                want = geo.scattering_deg() < deg
            got = geo.near_sun(deg)
            assert np.array_equal(got, want), (sz, saz, deg)
        assert want.sum() > 10  # the 45 deg disc holds pixels
        plain = SolarGeometry(zen, az, sz, saz, None)  # no view vectors: the same rule
        assert np.array_equal(plain.near_sun(45.0), plain.scattering_deg() < 45.0)


def test_near_sun_without_view_vectors_equals_the_whole_image_rule():
    """The zenith-band shortcut of near_sun (images of 4096 pixels and more) marks exactly
    the pixels of the scattering angle over the whole image, float32 and float64 views."""
    model = _camera()
    zen, az = model.view_directions(N, N)  # 161 x 161 >= 4096 pixels
    for dt in (np.float64, np.float32):
        z, a = zen.astype(dt), az.astype(dt)
        for sz, saz in ((20.0, 130.0), (0.3, 10.0), (75.0, 250.0), (89.0, 0.0)):
            geo = SolarGeometry(z, a, sz, saz, None)
            for deg in (2.5, 10.0, 45.0):
                with np.errstate(invalid="ignore"):
                    want = geo.scattering_deg() < deg
                assert np.array_equal(geo.near_sun(deg), want), (dt, sz, saz, deg)
            assert want.sum() > 100  # the 45 deg disc holds pixels


def test_frame_without_the_ratio_field_has_the_same_classes():
    model = _camera()
    zen, az = model.view_directions(N, N)
    sky = np.isfinite(zen) & (zen < 80)
    img = _sky_image().astype(np.float32)
    img[5:9, 70:90] = np.nan  # missing pixels: left out of the sky either way
    a = detect_frame(img, encoding="display", sky=sky)
    b = detect_frame(img, encoding="display", sky=sky, ratio=False)
    assert b.ratio is None and a.ratio is not None
    assert np.array_equal(a.classes, b.classes) and np.array_equal(a.sky_mask, b.sky_mask)
    assert a.cloud_fraction == b.cloud_fraction and 0 < a.total_cloud_fraction < 1
    assert not a.sky_mask[5:9, 70:90].any()
