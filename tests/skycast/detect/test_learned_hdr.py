"""The HDR learned classifier (method ``learned_hdr``): features, the shipped model against
twin truth on frames it was not trained on, its contract and a fresh tiny model.

Twin frames come from :func:`skycast.detect.training_hdr.hdr_twin_frames` with another seed
and year (2024) than the shipped model's training frames (seed 1, 2021).
"""

import numpy as np
import pytest

from skycast.detect.evaluate import confusion, scores
from skycast.detect.features import HDR_FEATURE_NAMES, RING_DEG, _ring_reference, hdr_features
from skycast.detect.interface import GeometryRequiredError, SolarGeometry, detect, encodings
from skycast.detect.learned import LearnedModel, detect_learned_hdr
from skycast.errors import BadInputError, ConfigError
from skycast.geometry.rays import scattering_angle_deg
from skycast.storage.models import SHIPPED_HDR_MODEL, load_learned_model, shipped_model_path


@pytest.fixture(scope="module")
def frames():
    from skycast.detect.training_hdr import hdr_twin_frames

    return list(hdr_twin_frames(4, seed=99, year=2024))


def _sky_grid(n=64):
    """An analytic zenith-up view: pixel (y, x) looks at zenith r * 90 deg, azimuth atan2."""
    yy, xx = np.mgrid[0:n, 0:n]
    dx, dy = (xx - n / 2 + 0.5) / (n / 2), (yy - n / 2 + 0.5) / (n / 2)
    r = np.hypot(dx, dy)
    zen = np.where(r < 1, 90 * r, np.nan).astype(np.float32)
    az = np.degrees(np.arctan2(dx, -dy)) % 360
    return zen, np.where(np.isfinite(zen), az, np.nan).astype(np.float32)


def test_ring_references_of_a_uniform_sky_are_zero_and_a_red_patch_stands_out():
    zen, az = _sky_grid()
    sky = np.isfinite(zen)
    img = np.zeros(zen.shape + (3,), np.float32)
    img[...] = (40.0, 60.0, 100.0)
    img[20:26, 20:26] = (90.0, 95.0, 100.0)  # a whitish cloud: R/B 0.9 against 0.4
    f = hdr_features(img, sky, zen, az, 30.0, 180.0)
    assert f.shape == zen.shape + (len(HDR_FEATURE_NAMES),)
    col = {n: f[..., i] for i, n in enumerate(HDR_FEATURE_NAMES)}
    np.testing.assert_allclose(col["zenith_deg"][sky], zen[sky])
    np.testing.assert_allclose(col["scattering_deg"][sky],
                               scattering_angle_deg(zen, az, 30.0, 180.0)[sky], atol=1e-4)
    assert (col["sun_zenith_deg"] == 30.0).all()
    blue = sky.copy()
    blue[16:30, 16:30] = False
    assert np.abs(col["lrbr_ring"][blue]).max() < 1e-5  # ln(0.4) - ln(p5 = 0.4)
    assert np.abs(col["lint_ring"][blue]).max() < 1e-5
    assert col["lrbr_ring"][22, 22] == pytest.approx(np.log(0.9 / 0.4), rel=1e-4)
    assert col["lint_ring"][22, 22] == pytest.approx(np.log(95.0 / (200.0 / 3)), rel=1e-4)


def test_ring_reference_is_the_percentile_of_each_ring():
    rng = np.random.default_rng(3)
    zen, az = _sky_grid(80)
    chi = scattering_angle_deg(zen, az, 40.0, 90.0)
    ok = np.isfinite(chi)
    v = rng.normal(size=zen.shape).astype(np.float32)
    ref = _ring_reference(v, chi, ok, 5.0)
    for k in (0, 3, 7):
        m = ok & (chi >= k * RING_DEG) & (chi < (k + 1) * RING_DEG)
        if m.sum() >= 20:
            assert np.allclose(ref[m], np.percentile(v[m], 5))
    assert np.isnan(ref[~ok]).all()


def test_shipped_hdr_model_beats_fixed_thresholds_on_unseen_twin_frames(frames):
    from skycast.detect.thresholds import detect_rbr

    m = load_learned_model(name=SHIPPED_HDR_MODEL)
    assert m.kind == "hdr" and m.booster.feature_name() == list(HDR_FEATURE_NAMES)
    assert m.meta["training"]["source"].startswith("synthetic twin")
    assert shipped_model_path(SHIPPED_HDR_MODEL).stat().st_size < 5e6
    c_hdr = np.zeros((3, 3), np.int64)
    c_rbr = np.zeros((3, 3), np.int64)
    for img, truth, zen, az, sz, saz in frames:
        sky = truth != 255
        p = detect_learned_hdr(img, model=m, zenith_deg=zen, azimuth_deg=az,
                               sun_zenith_deg=sz, sun_azimuth_deg=saz, sky=sky)
        assert p.shape == truth.shape and p.dtype == np.uint8 and (p[~sky] == 255).all()
        mask = sky & (scattering_angle_deg(zen, az, sz, saz) >= 5)
        c_hdr += confusion(truth, p, mask)
        c_rbr += confusion(truth, detect_rbr(img, sky=sky, encoding="linear"), mask)
    s_hdr, s_rbr = scores(c_hdr), scores(c_rbr)
    # measured 2026-12-15 on these four frames: learned_hdr 0.94 / 0.82 / 0.97 / 0.97 binary
    # per frame (three-class 0.74-0.84), rbr 0.87 / 0.77 / 0.99 / 0.89
    assert s_hdr["binary_accuracy"] > 0.9
    assert s_hdr["binary_accuracy"] > s_rbr["binary_accuracy"] + 0.02
    assert s_hdr["accuracy"] > 0.7


def test_learned_hdr_contract(frames):
    import cv2

    m = load_learned_model(name=SHIPPED_HDR_MODEL)
    img, truth, zen, az, sz, saz = frames[0]
    geo = SolarGeometry(zen, az, sz, saz)
    assert encodings("learned_hdr") == ("linear",) and "display" in encodings("hyta")
    with pytest.raises(GeometryRequiredError, match="needs solar geometry"):
        detect(img, "learned_hdr", encoding="linear", model=m)
    with pytest.raises(BadInputError, match="linear HDR radiance"):
        detect(np.clip(img / np.nanmax(img) * 255, 0, 255), "learned_hdr", geometry=geo,
               encoding="display", model=m)
    with pytest.raises(ConfigError, match="not an 'hdr' one"):
        detect(img, "learned_hdr", encoding="linear", geometry=geo, model=load_learned_model())
    with pytest.raises(ConfigError, match="needs model"):
        detect(img, "learned_hdr", encoding="linear", geometry=geo)
    with pytest.raises(BadInputError, match="do not match"):
        detect_learned_hdr(img, model=m, zenith_deg=zen[:-1], azimuth_deg=az[:-1],
                           sun_zenith_deg=sz, sun_azimuth_deg=saz)
    # a frame twice the size (each pixel 2 x 2, missing ones too) runs at the model's 320 px,
    # where it is the frame itself again, and comes back at full size
    big = cv2.resize(img, (640, 640), interpolation=cv2.INTER_NEAREST)
    bz = cv2.resize(zen, (640, 640), interpolation=cv2.INTER_NEAREST)
    ba = cv2.resize(az, (640, 640), interpolation=cv2.INTER_NEAREST)
    pb = detect_learned_hdr(big, model=m, zenith_deg=bz, azimuth_deg=ba, sun_zenith_deg=sz,
                            sun_azimuth_deg=saz)
    p = detect_learned_hdr(img, model=m, zenith_deg=zen, azimuth_deg=az, sun_zenith_deg=sz,
                           sun_azimuth_deg=saz)
    assert pb.shape == (640, 640) and (pb[~np.isfinite(bz)] == 255).all()
    both = (p != 255) & (pb[::2, ::2] != 255)
    assert (p[both] == pb[::2, ::2][both]).mean() > 0.999
    # the sun disc is not sky in the registry's output
    out = detect(img, "learned_hdr", encoding="linear", geometry=geo, model=m)
    near = geo.scattering_deg() < 2.5
    assert (out[near] == 255).all()


def test_tiny_hdr_model_trained_on_twin_beats_chance():
    from skycast.detect.training import train_booster
    from skycast.detect.training_hdr import hdr_training_samples, hdr_twin_frames

    fr = list(hdr_twin_frames(4, seed=5, sizes_px=(96,)))
    x, y, g = hdr_training_samples(fr[:3], pixels_per_frame=1500)
    assert x.shape[1] == len(HDR_FEATURE_NAMES) and set(np.unique(y)) <= {0, 1, 2}
    assert set(np.unique(g)) == {0, 1, 2}
    b = train_booster(x, y, rounds=15, params={"num_threads": 1},
                      features=HDR_FEATURE_NAMES)
    m = LearnedModel(b, {"kind": "hdr", "features": list(HDR_FEATURE_NAMES)}, "memory")
    img, truth, zen, az, sz, saz = fr[3]
    p = detect_learned_hdr(img, model=m, zenith_deg=zen, azimuth_deg=az, sun_zenith_deg=sz,
                           sun_azimuth_deg=saz, sky=truth != 255)
    assert scores(confusion(truth, p))["binary_accuracy"] > 0.7
