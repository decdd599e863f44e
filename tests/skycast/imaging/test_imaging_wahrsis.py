"""Real 8-bit JPEG brackets of the WAHRSIS imagers merged as HDR (Debevec-Malik).

Data: ../shared/data/wahrsis-stereo (BSD-3-Clause; Savoy et al., WAHRSIS, NTU Singapore,
repository FSavoy/cloud-base-reconstruction). One capture, 2015-10-29 12:58:01 Singapore time,
three exposures per camera (exposure times from configs/instruments/wahrsis3.yaml, wahrsis4.yaml).
Images are decimated 4x by taking every 4th pixel (pixel codes unchanged) to keep the test fast.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import ndimage

from skycast.imaging.pipeline import process_jpeg_bracket
from skycast.imaging.response import recover_response
from skycast.storage.configs import load_config

pytestmark = pytest.mark.data
STEP = 4


def _load(shared_data, configs_dir, cam):
    cfg = load_config(configs_dir / "instruments" / f"{cam}.yaml", "instrument")
    folder = shared_data / "wahrsis-stereo" / cam
    imgs = []
    for label in cfg.exposure_labels:
        path = folder / f"2015-10-29-12-58-01-{cam}-{label}.jpg"
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        assert bgr is not None, path
        assert bgr.shape[:2] == (cfg.height, cfg.width), path
        imgs.append(np.ascontiguousarray(bgr[::STEP, ::STEP, ::-1]))  # RGB
    h, w = imgs[0].shape[:2]
    rr, cc = np.mgrid[0:h, 0:w] * STEP
    c0, r0 = cfg.circle_center_xy_px
    inside = (rr - r0) ** 2 + (cc - c0) ** 2 < (0.95 * cfg.circle_radius_px) ** 2
    return cfg, imgs, inside


@pytest.fixture(scope="module", params=["wahrsis3", "wahrsis4"])
def merged(request, shared_data, configs_dir):
    cfg, imgs, inside = _load(shared_data, configs_dir, request.param)
    g = recover_response(imgs, cfg.exposure_times_s)
    e = process_jpeg_bracket(imgs, cfg.exposure_times_s, response=g)
    return request.param, cfg, imgs, inside, g, e


def test_response_is_monotonic_and_consistent_with_exposure_times(merged):
    cam, cfg, imgs, inside, g, e = merged
    assert np.all(np.diff(g[3:253], axis=0) > 0), cam
    t = np.asarray(cfg.exposure_times_s)
    # linearised values of the same pixel in consecutive exposures scale with exposure time
    for a, b in [(0, 1), (1, 2)]:
        za, zb = imgs[a][..., 1].astype(int), imgs[b][..., 1].astype(int)
        ok = inside & (za >= 20) & (za <= 230) & (zb >= 20) & (zb <= 230)
        ratio = np.median(np.exp(g[zb[ok], 1] - g[za[ok], 1]))
        assert ratio == pytest.approx(t[b] / t[a], rel=0.1), (cam, a, b)


def test_merged_radiance_increases_with_each_exposures_pixel_value(merged):
    """Inside the sky circle, the median merged radiance of all pixels with code Z in exposure j
    rises strictly with Z, for every exposure and channel, over every unsaturated code (< 255)
    above the JPEG black level (>= 3) with at least 100 pixels."""
    cam, cfg, imgs, inside, g, e = merged
    for j, im in enumerate(imgs):
        for c in range(3):
            z = im[..., c][inside]
            val = e[..., c][inside]
            counts = np.bincount(z, minlength=256)
            codes = [v for v in range(3, 255) if counts[v] >= 100]
            med = np.array([np.median(val[z == v]) for v in codes])
            assert len(codes) > 100, (cam, j, c)
            assert np.all(np.diff(med) > 0), (cam, j, c, np.array(codes)[1:][np.diff(med) <= 0])


def test_all_finite_and_sun_brightest(merged):
    """The sun (in both fields of view: the largest region saturated in all channels even in
    the shortest exposure) is finite and the brightest part of the merged image."""
    cam, cfg, imgs, inside, g, e = merged
    assert np.all(np.isfinite(e)) and np.all(e > 0)
    lum = e @ np.array([0.2126, 0.7152, 0.0722])
    sat = np.all(imgs[0] == 255, axis=-1)
    lab, n = ndimage.label(sat)
    assert n >= 1, cam
    sizes = ndimage.sum(sat, lab, range(1, n + 1))
    sun = lab == (1 + int(np.argmax(sizes)))
    assert sun.sum() >= 50 and inside[sun].all(), cam
    # compact: a disc-like blob, not a saturated strip along the horizon
    rows, cols = np.nonzero(sun)
    assert np.ptp(rows) < 40 and np.ptp(cols) < 40, cam
    sky = inside & ~sun
    assert lum[sun].min() >= np.percentile(lum[sky], 99.9), cam
    assert sun.ravel()[np.argmax(lum)], cam
    # every pixel saturated in the shortest exposure is a finite value at the bracket's top
    assert np.all(lum[sat] >= np.percentile(lum[inside & ~sat], 99.0)), cam
