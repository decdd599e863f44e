"""The twin's sensor model and characterisation scenes (planted truth, seed section 2.5)."""

import numpy as np
import pandas as pd
import pytest

from skycast.twin.lab import chart_layout, lab_context, parse_lab_scene
from skycast.twin.render import expose_usi as expose_usi_render
from skycast.twin.scene import parse_scene
from skycast.twin.sensor import (
    USI_FULL_WELL_E,
    USI_GAIN_COUNTS_PER_E,
    USI_READ_NOISE_COUNTS,
    USI_SENSITIVITY,
    Nonlinearity,
    SensorModel,
    SensorSpec,
    expose_usi,
    fixed_pattern,
)
from skycast.twin.stray_light import StrayLightSpec, stray_light_radiance

SITE = {"id": "s", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}


def _cam(n=96):
    return parse_scene({"id": "t", "site": SITE,
                        "cameras": [{"id": "c", "image_size": [n, n]}]}).cameras[0]


def _plain_expose(rgb, cam, rng, dark, prnu, times):
    """The plain sensor equation of the twin's archive scenes, written out."""
    from skycast.twin.sensor import SMEAR_CHANNEL_WEIGHT, USI_SMEAR_S, bayer_channels

    h, w = rgb.shape[:2]
    ch = bayer_channels((h, w), cam.bayer_pattern)
    lum = np.take_along_axis(rgb, ch[..., None], axis=2)[..., 0]
    rate = lum.astype(np.float32) * np.float32(USI_SENSITIVITY) * prnu
    smear = (rate * SMEAR_CHANNEL_WEIGHT[ch]).sum(axis=0, keepdims=True) * np.float32(USI_SMEAR_S)
    out = []
    for t in times:
        e = np.minimum(rate * np.float32(t) + smear, USI_FULL_WELL_E)
        e = e + np.sqrt(e) * rng.standard_normal((h, w), dtype=np.float32)
        e = np.minimum(e, np.float32(USI_FULL_WELL_E))
        c = e * np.float32(USI_GAIN_COUNTS_PER_E) + dark
        c += rng.standard_normal((h, w), dtype=np.float32) * np.float32(USI_READ_NOISE_COUNTS)
        out.append(np.clip(np.rint(c), 0, 4095).astype(np.uint16))
    return out


def test_plain_spec_is_the_archive_scenes_sensor():
    cam = _cam()
    dark, prnu = fixed_pattern(cam, seed=3)
    rgb = np.random.default_rng(0).uniform(0, 300, (96, 96, 3)).astype(np.float32)
    rgb[40:43, 40:43] = 1e7  # a saturated sun
    a = expose_usi(rgb, cam, rng=np.random.default_rng(5), dark=dark, prnu=prnu)
    b = _plain_expose(rgb, cam, np.random.default_rng(5), dark, prnu, cam.exposure_times_s)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert expose_usi_render is expose_usi  # render.py keeps the name


def test_dark_current_doubles_every_nine_degrees():
    cam = _cam()
    base = SensorSpec(dark_current_e_per_s=25.0, temperature_c=25.0)
    warm = base.model_copy(update={"temperature_c": 34.0})
    m0 = SensorModel.build(cam, base, seed=1)
    m1 = SensorModel.build(cam, warm, seed=1)
    np.testing.assert_allclose(m1.dark_rate / m0.dark_rate, 2.0, rtol=1e-5)
    assert base.dark_rate_factor(16.0) == pytest.approx(0.5)


def test_hot_pixels_prnu_halves_and_nonlinearity():
    cam = _cam(128)
    nl = Nonlinearity(low_amplitude=0.1, low_scale_counts=120, high_amplitude=0.02,
                      high_knee_counts=4055, high_width_counts=800)
    spec = SensorSpec(hot_pixel_fraction=0.002, dark_current_e_per_s=25.0,
                      half_gain_ratio=1.012, prnu_sigma=0.01, nonlinearity=nl)
    m = SensorModel.build(cam, spec, seed=2)
    assert m.hot.sum() == round(0.002 * 128 * 128)
    assert np.median(m.dark_rate[m.hot]) > 20 * np.median(m.dark_rate[~m.hot])
    assert np.std(m.prnu) == pytest.approx(0.01, rel=0.05)
    assert m.half_gain[0, -1] == pytest.approx(1.012) and m.half_gain[0, 0] == 1.0
    assert m.deviation(0.0) == pytest.approx(-0.1 - 0.02 * np.exp(-4055 / 800))
    lo, hi = m.linear_window_counts(0.01)
    assert 250 < lo < 350 and 3400 < hi < 3700  # the planted window (not the seed's 409-3686)
    # noise-free frames follow the model exactly
    flat = m.expose(np.full((128, 128), 1e5, np.float32), 0.01, rng=None)
    s = (1e5 * 0.01 + m.dark_signal_e(0.01)) * 0.174 * m.half_gain  # light and dark electrons
    np.testing.assert_allclose(flat, m.bias + s * (1 + m.deviation(s)), rtol=1e-5, atol=0.01)


def test_stray_light_mean_fraction_is_the_planted_level():
    from skycast.twin.generate import radiance_image
    from skycast.twin.render import prepare_camera
    from skycast.twin.world import TwinWorld

    sc = parse_scene({"id": "t", "site": SITE, "cameras": [{"id": "c", "image_size": [128, 128]}],
                      "aerosol": {"stray_light": 0.0}})
    view = prepare_camera(sc.cameras[0])
    state = TwinWorld(sc).state(pd.Timestamp("2024-05-01T18:00:00Z"))
    sky, _ = radiance_image(view, state, sc)
    spec = StrayLightSpec(level=0.12)
    extra = stray_light_radiance(sky, view, state, spec)
    ok = view.valid & (sky.mean(-1) > 0)
    assert np.mean(extra.mean(-1)[ok] / sky.mean(-1)[ok]) == pytest.approx(0.12, rel=1e-3)
    assert stray_light_radiance(sky, view, state, spec, sun_transmission=0.0).max() == 0


def test_characterisation_scene_parses_and_lays_out_the_chart(configs_dir):
    sc = parse_lab_scene((configs_dir / "twin" / "characterise.yaml").read_text())
    assert sc.kind == "characterisation" and sc.dark.repeats == 10
    assert len(sc.dark.exposure_times_ms) == 25  # seed 2.5.2: 25 times, 1 ms to 2 s
    assert sc.dark.exposure_times_ms[0] == 1 and sc.dark.exposure_times_ms[-1] == 2000
    boxes = chart_layout((256, 256))
    assert boxes.shape == (24, 4) and boxes[:, 1].max() <= 256
    ctx = lab_context(sc.model_copy(update={"camera": sc.camera.model_copy(
        update={"image_size": (64, 64)})}))
    assert ctx.model.shape == (64, 64)
