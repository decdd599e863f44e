"""Photon transfer (seed 2.5.1, fig. 2.11a), PRNU and the flat reference (seed 2.5.3)."""

import numpy as np
import pytest

from skycast.characterise.flats import characterise_flats
from skycast.characterise.interface import METHODS, get_method
from skycast.characterise.prnu import flat_reference, prnu_map, prnu_percent, smooth_surface
from skycast.characterise.ptc import PTCBins, fit_ptc
from skycast.characterise.stack import channel_index, levels_from_arrays
from skycast.errors import BadInputError

GAIN = 0.174  # counts per electron (seed 2.5.6)
RN = 3.6


def test_surface_reproduces_a_fifth_order_polynomial_per_channel():
    h, w = 120, 160
    r = (np.arange(h) - (h - 1) / 2) / (h / 2)
    c = (np.arange(w) - (w - 1) / 2) / (w / 2)
    rr, cc = np.meshgrid(r, c, indexing="ij")
    img = 1000 + 300 * rr**2 - 200 * cc**3 * rr**2 + 50 * cc**5
    idx = channel_index((h, w), "RGGB")
    img = img * np.array([0.8, 1.0, 0.7])[idx]
    np.testing.assert_allclose(smooth_surface(img, pattern="RGGB", step=1), img, rtol=1e-5)


def test_prnu_percent_removes_the_temporal_noise():
    rng = np.random.default_rng(0)
    shape = (200, 240)
    b = 1 + rng.normal(0, 0.01, shape)
    vign = np.fromfunction(lambda y, x: 1 - 0.3 * (((y - 100) / 100) ** 2 + ((x - 120) / 100) ** 2),
                           shape)
    noise_rel = 0.008
    sig = 2000 * b * vign * (1 + rng.normal(0, noise_rel, shape))
    bm, surf = prnu_map(sig)
    out = prnu_percent(bm, noise_rel_var=np.full(shape, noise_rel**2))
    assert out["pooled"] == pytest.approx(100 * np.std(b), abs=0.02)  # 0.02 percentage points
    flat = flat_reference(sig, method="uniform")
    assert flat.mean() == pytest.approx(1.0, abs=1e-6)
    sflat = flat_reference(sig, method="surface")
    assert np.std(sflat) == pytest.approx(np.std(bm), rel=0.05)  # no vignetting left


def test_flat_methods_registry():
    assert set(METHODS.names()) == {"uniform", "surface"}
    assert get_method("uniform")(np.full((4, 4), 5.0)).mean() == pytest.approx(1.0)
    with pytest.raises(BadInputError, match="not above the dark level"):
        flat_reference(np.zeros((4, 4)))


def _flats(seed=0, shape=(96, 96), reps=6):
    rng = np.random.default_rng(seed)
    b = 1 + rng.normal(0, 0.01, shape)
    rate_e = 4e5 * b  # e- per s
    times = np.geomspace(2e-5, 0.2, 22)
    stacks = []
    for t in times:
        e = np.minimum(rng.poisson(rate_e * t, (reps, *shape)), 23_600)
        c = e * GAIN + 40 + rng.normal(0, RN, (reps, *shape))
        stacks.append(np.clip(np.rint(c), 0, 4095).astype(np.uint16))
    return times, stacks, b


def test_photon_transfer_gain_read_noise_full_well_on_a_linear_sensor():
    times, stacks, b = _flats()
    res = characterise_flats(levels_from_arrays(times, stacks), full_scale=4095, dark=40.0)
    s = res.summary()
    assert s["gain_e_per_count"] == pytest.approx(1 / GAIN, rel=0.02)
    assert s["read_noise_counts"] == pytest.approx(RN, rel=0.03)
    # the ADC (4055 net counts) clips before the well (23,600 e- = 4106 counts); the levels
    # 1.55x apart place the collapse between the last unclipped level (3734) and the clip
    assert 3734 <= s["saturation_counts"] <= 4055
    assert s["dynamic_range_db"] == pytest.approx(20 * np.log10(4055 / RN), abs=0.4)
    assert s["prnu_percent"] == pytest.approx(100 * np.std(b), abs=0.1)
    assert s["dark_source"] == "bias given"


def test_bias_estimated_without_a_dark_series():
    times, stacks, _ = _flats(seed=1)
    res = characterise_flats(levels_from_arrays(times, stacks), full_scale=4095)
    assert res.bias_counts == pytest.approx(40.0, abs=1.0)
    assert res.summary()["gain_e_per_count"] == pytest.approx(1 / GAIN, rel=0.03)


def test_ptc_fit_needs_bins():
    bins = PTCBins(1, 4095)
    with pytest.raises(BadInputError, match="photon-transfer bins"):
        fit_ptc(bins, fit_range=(100, 1000))


def test_single_repeat_is_named():
    stacks = [np.full((1, 8, 8), 100, np.uint16), np.full((1, 8, 8), 200, np.uint16)]
    with pytest.raises(BadInputError, match="frame 1ms_00: only one frame at 1 ms"):
        characterise_flats(levels_from_arrays([0.001, 0.002], stacks), full_scale=4095)
