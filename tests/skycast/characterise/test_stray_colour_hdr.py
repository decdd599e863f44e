"""Stray light (seed 2.5.7), colour correction (2.5.8) and HDR noise (2.5.6) on known input."""

import numpy as np
import pytest

from skycast.characterise.colour import (
    COLORCHECKER_SRGB,
    fit_colour_matrix,
    patch_means,
    reference_linear_rgb,
)
from skycast.characterise.hdr_noise import hdr_noise
from skycast.characterise.stray_light import stray_light
from skycast.errors import BadInputError
from skycast.imaging.color import USI_D75_CCM


def _sky(h=160, w=160):
    yy, xx = np.mgrid[0:h, 0:w]
    base = 100 + 0.3 * yy
    return np.stack([0.5 * base, 0.8 * base, base], -1).astype(np.float64)


def test_stray_light_fraction_rbr_and_principal_plane_spots():
    i1 = _sky()
    h, w, _ = i1.shape
    cx, cy, sx, sy = 79.5, 79.5, 110.0, 60.0
    yy, xx = np.mgrid[0:h, 0:w]
    stray = np.full((h, w), 0.10)
    for k in (-1.0, -0.5):  # spots on the principal plane, opposite the sun
        gx, gy = cx + k * (sx - cx), cy + k * (sy - cy)
        stray += 1.5 * np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * 3.0**2))
    lum = i1.mean(-1)
    i2 = i1 + (stray * lum)[..., None] * np.ones(3)  # neutral (white) stray light
    i2[int(sy) - 2: int(sy) + 3, int(sx) - 2: int(sx) + 3] = 1e6  # the sun
    shade = (xx - sx) ** 2 + (yy - sy) ** 2 < 8**2
    i1 = i1.copy()
    i1[shade] = 2.0  # the hand-held shade
    res = stray_light(i1, i2, center_xy_px=(cx, cy))
    assert res.sun_xy_px == pytest.approx((sx, sy), abs=1.0)
    assert not res.mask[shade].any()
    truth = stray[res.mask].mean()
    assert res.mean_fraction == pytest.approx(truth, abs=0.002)
    assert res.mean_rbr_shift > 0  # white light raises the RBR of a blue sky
    assert res.plane["band_ratio"] > 1.5
    peaks = res.plane["peaks_u"]
    for k in (-1.0, -0.5):
        assert min(abs(p - k) for p in peaks) < 0.08


def test_stray_light_rejects_mismatched_pairs():
    with pytest.raises(BadInputError, match="differ in size"):
        stray_light(np.ones((10, 10, 3)), np.ones((12, 10, 3)))


def test_colour_matrix_recovered_with_white_preserved():
    ref = reference_linear_rgb()
    assert ref.shape == (24, 3) and COLORCHECKER_SRGB[18].tolist() == [243, 243, 242]
    true_ccm = USI_D75_CCM / USI_D75_CCM.sum(axis=1, keepdims=True)  # rows sum to 1
    camera = np.linalg.inv(true_ccm)
    measured = 123.0 * ref @ camera.T
    res = fit_colour_matrix(measured, ref, white_index=18)
    # exact up to the white patch normalisation (its reference is not quite neutral: 0.1 %)
    np.testing.assert_allclose(res.ccm, true_ccm, rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(res.corrected[18], ref[18], atol=1e-12)
    assert res.rms_after < 1e-8 < res.rms_before


def test_patch_means_and_bad_boxes():
    img = np.zeros((20, 30, 3))
    img[2:8, 3:9] = (1, 2, 3)
    np.testing.assert_allclose(patch_means(img, [[2, 8, 3, 9]]), [[1, 2, 3]])
    with pytest.raises(BadInputError, match="outside"):
        patch_means(img, [[2, 80, 3, 9]])


def test_hdr_noise_follows_eq_2_7():
    rng = np.random.default_rng(0)
    gain, rn, bias = 0.174, 3.6, 40.0
    times = (0.003, 0.012, 0.048)
    h, w = 64, 96
    rate = np.exp(np.linspace(np.log(2e4), np.log(2e7), w))[None].repeat(h, 0)  # e- per s

    def bracket():
        fr = []
        for t in times:
            e = np.minimum(rng.poisson(rate * t), 23_600)
            fr.append(np.clip(np.rint(e * gain + bias + rng.normal(0, rn, (h, w))), 0, 4095))
        return np.stack(fr).astype(np.uint16)

    res = hdr_noise(((f"b{i}", bracket()) for i in range(12)), times, full_scale=4095,
                    gain_counts_per_e=gain, read_noise_counts=rn, dark=bias)
    s = res.summary()
    assert s["hdr_noise_over_model_median"] == pytest.approx(1.0, abs=0.08)
    assert s["hdr_noise_over_shot_limit_median"] >= s["hdr_noise_over_model_median"]
    with pytest.raises(BadInputError, match="two or more"):
        hdr_noise(iter([("b", bracket())]), times, full_scale=4095, gain_counts_per_e=gain,
                  read_noise_counts=rn)
