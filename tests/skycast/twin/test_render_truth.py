"""Rendering through the camera model, sensor models and per-image truth: self-consistency."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.twin.generate import render_frame
from skycast.twin.render import (
    USI_GAIN_COUNTS_PER_E,
    USI_READ_NOISE_COUNTS,
    USI_SENSITIVITY,
    expose_usi,
    fixed_pattern,
    layer_intersections,
    prepare_camera,
    shadowband_mask,
    trace_radiance,
)
from skycast.twin.world import TwinWorld

from .conftest import LAYER, NOON, make_scene

TWO_CAMERAS = [
    {"id": "a", "image_size": [240, 240], "radial_k": [0.0, -0.004], "tilt_deg": 0.8,
     "tilt_azimuth_deg": 120.0, "rotation_deg": 3.0},
    {"id": "b", "position_enu_m": [950.0, 250.0, -5.0], "image_size": [240, 240],
     "center_xy_px": [121.3, 118.4], "decentering_p": [0.0005], "rotation_deg": -4.0,
     "tilt_deg": 1.2, "tilt_azimuth_deg": 300.0},
]


@pytest.fixture(scope="module")
def pair():
    sc = make_scene([LAYER], cameras=TWO_CAMERAS)
    world = TwinWorld(sc)
    state = world.state(NOON)
    views = [prepare_camera(c) for c in sc.cameras]
    frames = [render_frame(v, state, sc, keep_radiance=True) for v in views]
    return sc, state, views, frames


def _point_direction(view, pts_e, pts_n, h):
    e0, n0, u0 = view.camera.position_enu_m
    d = np.stack([pts_e - e0, pts_n - n0, np.full_like(pts_e, h - u0)], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    zen = np.degrees(np.arccos(d[..., 2]))
    az = np.degrees(np.arctan2(d[..., 0], d[..., 1])) % 360
    return zen, az


def test_truth_pixel_roundtrip_through_layer(pair):
    sc, state, views, frames = pair
    v, f = views[0], frames[0]
    # within 50 deg the pixel footprint (< 2 grid cells) samples the full-resolution field
    yy, xx = np.nonzero((f.cloud_class == 2) & (v.zenith_deg < 50))
    assert len(yy) > 300
    h = sc.layers[0].base_height_m
    e, n = layer_intersections(v, h, v.zenith_deg[yy, xx], v.azimuth_deg[yy, xx])
    assert np.all(state.layers[0].sample(e, n) >= sc.thin_max_optical_depth)
    zen, az = _point_direction(v, e, n, h)
    px, py = v.model.project(zen, az)
    assert np.max(np.hypot(px - xx, py - yy)) < 0.01  # [px]


def test_two_cameras_see_the_same_cloud(pair):
    sc, state, views, frames = pair
    (va, vb), (fa, fb) = views, frames
    h = sc.layers[0].base_height_m
    ok = fa.cloud_class != 255
    yy, xx = np.nonzero(ok & (va.zenith_deg < 60))
    e, n = layer_intersections(va, h, va.zenith_deg[yy, xx], va.azimuth_deg[yy, xx])
    zen, az = _point_direction(vb, e, n, h)
    bx, by = vb.model.project(zen, az)
    inside = np.isfinite(bx) & (zen < 70)
    # the sub-pixel position in b back-projects onto the same point of the layer
    zb, ab = vb.model.backproject(bx[inside], by[inside])
    eb, nb = layer_intersections(vb, h, zb, ab)
    assert np.max(np.hypot(eb - e[inside], nb - n[inside])) < 0.5  # [m]
    bx, by = np.rint(bx[inside]).astype(int), np.rint(by[inside]).astype(int)
    cls_a = fa.cloud_class[yy[inside], xx[inside]]
    cls_b = fb.cloud_class[by, bx]
    # compare away from cloud edges: the 3x3 neighbourhood in b has one class
    from scipy.ndimage import maximum_filter, minimum_filter

    cb = np.where(fb.cloud_class == 255, 0, fb.cloud_class > 0).astype(np.uint8)
    uniform = (maximum_filter(cb, 3) == minimum_filter(cb, 3))[by, bx]
    both = (cls_b != 255) & uniform
    agree = (cls_a[both] > 0) == (cls_b[both] > 0)
    assert both.sum() > 3000
    assert agree.mean() > 0.97
    # and the truth cloud-base raster gives the layer height
    base = fb.cloud_base_m[by, bx][both & (cls_b > 0)]
    np.testing.assert_allclose(base, h)


def test_sun_pixel_is_saturated_and_smeared(pair):
    sc, state, views, frames = pair
    v, f = views[0], frames[0]
    sx, sy = f.sun_xy
    assert np.isfinite(sx)
    zen, az = v.model.backproject(np.array(sx), np.array(sy))
    assert float(zen) == pytest.approx(state.sun_zenith_deg, abs=1e-4)
    t0 = f.raw[0].astype(float)
    tr = trace_radiance(v, state)
    if tr.tau[tr.sun_disc].max() == 0:  # sun not behind cloud at this instant
        assert t0[int(round(sy)), int(round(sx))] >= 4000
    assert (f.cloud_class[int(round(sy)), int(round(sx))]) == 255


def test_clear_sky_and_cloud_colour_in_rendered_radiance():
    clear = make_scene([])
    st = TwinWorld(clear).state(NOON)
    v = prepare_camera(clear.cameras[0])
    rad = render_frame(v, st, clear, keep_radiance=True).radiance
    tr = trace_radiance(v, st)
    from skycast.twin.render import to_image

    chi = to_image(v, tr.chi_deg)
    rbr = _rbr(rad)
    away = v.valid & (chi > 45) & (v.zenith_deg < 60)
    horizon = v.valid & (chi > 45) & (v.zenith_deg > 78)
    circum = v.valid & (chi < 15) & (chi > 3)
    assert 0.45 < np.median(rbr[away]) < 0.68
    assert np.median(rbr[horizon]) > np.median(rbr[away]) + 0.1
    assert np.median(rbr[circum]) > np.median(rbr[away]) + 0.12
    overcast = make_scene([{**LAYER, "cover_fraction": 1.0, "optical_depth": 20.0}])
    st2 = TwinWorld(overcast).state(NOON)
    rad2 = render_frame(v, st2, overcast, keep_radiance=True).radiance
    rbr2 = _rbr(rad2)
    assert np.median(rbr2[away]) > 0.85
    assert np.median(rad2[away].mean(-1)) > np.median(rad[away].mean(-1))


def test_usi_noise_dark_and_hdr_merge(cumulus_scene):
    from skycast.imaging.pipeline import process_raw_bracket

    cam = cumulus_scene.cameras[0]
    dark, prnu = fixed_pattern(cam)
    assert 32 <= dark.min() and dark.max() <= 47 and abs(np.median(dark) - 40) < 3
    h, w = dark.shape
    flat = np.full((h, w, 3), 30.0, dtype=np.float32)  # uniform radiance [W m-2 sr-1]
    f1 = expose_usi(flat, cam, rng=np.random.default_rng(1), dark=dark, prnu=prnu)
    f2 = expose_usi(flat, cam, rng=np.random.default_rng(2), dark=dark, prnu=prnu)
    assert all(f.dtype == np.uint16 and f.max() <= 4095 for f in f1)
    t = cam.exposure_times_s[1]
    e = 30.0 * USI_SENSITIVITY * t * prnu  # prnu: PRNU x vignetting (the flat field)
    var = np.var(f1[1].astype(float) - f2[1].astype(float)) / 2
    expect = np.mean(USI_GAIN_COUNTS_PER_E**2 * e + USI_READ_NOISE_COUNTS**2)
    assert var == pytest.approx(expect, rel=0.1)  # shot + read noise
    hdr = process_raw_bracket(np.stack(f1), cam.exposure_times_s, bayer_pattern="RGGB",
                              full_scale=4095, dark=dark, flat=prnu)
    ratio = hdr[10:-10, 10:-10] / 30.0
    expect_ratio = USI_SENSITIVITY * cam.exposure_times_s[-1] * USI_GAIN_COUNTS_PER_E
    assert np.median(ratio) == pytest.approx(expect_ratio, rel=0.02)


def test_smear_in_sun_column_worse_in_red(cumulus_scene):
    cam = cumulus_scene.cameras[0]
    dark, prnu = fixed_pattern(cam)
    rad = np.zeros(dark.shape + (3,), dtype=np.float32)
    rad[100:102, 100:102] = 1.0e7  # a sun-like spot
    fr = expose_usi(rad, cam, rng=np.random.default_rng(0), dark=dark, prnu=np.ones_like(prnu))
    col = fr[0][:90].astype(float)  # rows above the spot
    assert col[:, 100].mean() > col[:, 90].mean() + 50  # R/G column (RGGB: even col R)
    assert col[:, 100].mean() > col[:, 101].mean()  # red column smears more than green/blue


def test_tsi_shadowband_hides_fourteen_percent_and_the_sun():
    sc = make_scene([], cameras=[{"id": "t", "kind": "tsi", "image_size": [320, 240],
                                  "projection": "equidistant"}])
    v = prepare_camera(sc.cameras[0])
    assert v.model.mirrored
    st = TwinWorld(sc).state(NOON)
    band = shadowband_mask(v, st.sun_azimuth_deg)
    sky = v.valid & (v.zenith_deg < 80)
    frac = band[sky].sum() / sky.sum()
    assert frac == pytest.approx(0.14, abs=0.015)
    f = render_frame(v, st, sc)
    sx, sy = f.sun_xy
    assert band[int(round(sy)), int(round(sx))]
    assert np.all(f.cloud_class[band] == 255)
    assert f.raw.dtype == np.uint8 and f.raw.shape == (240, 320, 3)
    assert np.median(f.raw[band]) < 20  # the dark band


def _veil(tau):
    return {"id": "ci", "base_height_m": 8000.0, "cover_fraction": 1.0, "optical_depth": tau,
            "texture_scale_m": 20000.0, "grid_size": 256, "grid_spacing_m": 80.0, "seed": 5}


def test_visible_contrast_is_above_the_sensor_noise():
    """The truth's visibility limit (3 % change of R / B or brightness) is 2-4 standard
    deviations of one pixel's R / B of the noisier sensor (the USI-like HDR composite), measured
    on a clear sky rendered twice with independent noise."""
    from skycast.imaging.pipeline import process_raw_bracket
    from skycast.twin.truth import VISIBLE_CONTRAST

    sig = {}
    for cam in ({"id": "usi1", "image_size": [200, 200]},
                {"id": "t", "kind": "tsi", "image_size": [200, 150],
                 "projection": "equidistant"}):
        imgs = []
        for seed in (7, 8):
            sc = make_scene([], cameras=[cam], seed=seed)
            v = prepare_camera(sc.cameras[0])
            fixed = fixed_pattern(sc.cameras[0], seed=7)
            f = render_frame(v, TwinWorld(sc).state(NOON), sc, fixed=fixed)
            if f.kind == "usi":
                img = process_raw_bracket(np.stack(f.raw), sc.cameras[0].exposure_times_s,
                                          bayer_pattern="RGGB", full_scale=4095,
                                          dark=fixed[0], flat=fixed[1])
            else:
                img = f.raw.astype(np.float64)
            imgs.append(img)
        a, b = imgs
        m = (f.cloud_class == 0) & (v.zenith_deg < 60) & (a[..., 2] > 0) & (b[..., 2] > 0)
        qa, qb = a[..., 0][m] / a[..., 2][m], b[..., 0][m] / b[..., 2][m]
        sig[f.kind] = np.std(qa - qb) / np.sqrt(2) / np.median(qa)
    assert 0.003 < sig["tsi"] < sig["usi"] < 0.02
    assert 2.0 * sig["usi"] < VISIBLE_CONTRAST < 4.0 * sig["usi"]


def test_truth_calls_a_veil_cloud_where_it_shows():
    """Contrast rule: a uniform veil of optical depth 0.01 shows near the sun (forward
    scattering) and not 90 deg away from it; one of 0.1 shows nearly everywhere."""
    from skycast.twin.render import to_image

    out = {}
    for tau in (0.01, 0.1):
        sc = make_scene([_veil(tau)])
        v = prepare_camera(sc.cameras[0])
        st = TwinWorld(sc).state(NOON)
        f = render_frame(v, st, sc)
        chi = to_image(v, trace_radiance(v, st, haze=sc.aerosol.haze).chi_deg)
        ok = f.cloud_class != 255
        out[tau] = [(f.cloud_class[ok & (chi >= lo) & (chi < hi)] == 1).mean()
                    for lo, hi in ((5, 20), (90, 180))]
        # every cloud pixel has a base height (the veil's)
        cloud = f.cloud_class == 1
        np.testing.assert_allclose(f.cloud_base_m[cloud], 8000.0)
    assert out[0.01][0] > 0.9 and out[0.01][1] < 0.1
    assert out[0.1][0] > 0.95 and out[0.1][1] > 0.8  # the rest: near the white horizon


def _rbr(rad):
    """Red/blue radiance ratio; NaN outside the sky (no blue radiance: not a 0/0 warning)."""
    b = rad[..., 2]
    return np.divide(rad[..., 0], b, out=np.full(b.shape, np.nan), where=b > 0)
