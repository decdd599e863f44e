"""Lab series as labs record them: 0-ms bias frames first, flats from 0 to saturation, or a
series that stays low (seed sections 2.5.1-2.5.4).

The simulated sensor follows the seed's noise model: counts ``c = a + g e + n_r`` with a bias
``a`` (eq. 2.5's ``a_ij,0``, ~40 counts, seed 2.5.2), Poisson electrons ``e`` (shot noise
``sqrt(e)``, the 2.5.6 model behind eq. 2.7), gain ``g`` = 0.174 counts per electron and read
noise ``n_r``; the well holds 23,600 e- (seed 2.5.1), the 12-bit ADC clips at 4095. So the
temporal variance is ``g^2 e + s_r^2 = g mu + s_r^2`` (the photon transfer relation), its
slope ``g`` gives the gain ``1 / g`` = 5.747 e- per count, and the response is exactly linear
up to the clip.
"""

import re

import numpy as np
import pytest

from skycast.characterise.flats import characterise_flats
from skycast.characterise.linearity import series_samples
from skycast.characterise.stack import levels_from_arrays
from skycast.storage.lab_frames import open_lab_series, write_lab_frame

G = 0.174  # counts per electron (seed 2.5.6)
RN = 3.6  # read noise [counts]
BIAS = 40.0  # [counts] (seed 2.5.2)
WELL = 23_600  # [e-] (seed 2.5.1)
RATE = 2e5  # [e- per s per pixel]


def _series(top_fraction, n_levels, *, shape=(80, 80), reps=6, seed=0, fpn=0.0):
    """0-ms bias frames, then ``n_levels`` exposures evenly spaced up to ``top_fraction`` of
    full scale (net). ``fpn``: sd of a per-pixel bias pattern [counts]."""
    rng = np.random.default_rng(seed)
    prnu = 1 + rng.normal(0, 0.01, shape)
    bias = BIAS + rng.normal(0, fpn, shape) if fpn else BIAS
    t_top = top_fraction * 4095 / G / RATE
    times = [0.0, *np.linspace(0, t_top, n_levels + 1)[1:]]
    stacks = []
    for t in times:
        e = np.minimum(rng.poisson(RATE * prnu * t, (reps, *shape)), WELL)
        c = bias + G * e + rng.normal(0, RN, (reps, *shape))
        stacks.append(np.clip(np.rint(c), 0, 4095).astype(np.uint16))
    return times, stacks, prnu


@pytest.fixture(scope="module")
def full_range():
    """Bias frames, then 20 levels from 5 % of full scale to 20 % past saturation."""
    times, stacks, prnu = _series(1.2, 24, fpn=3.0)
    res = characterise_flats(levels_from_arrays(times, stacks), full_scale=4095)
    raw = [float(np.median(s)) for s in stacks[1:]]
    return res, raw, prnu


def test_bias_frames_are_the_bias_and_give_the_read_noise(full_range):
    res, _, prnu = full_range
    s = res.summary()
    assert s["dark_source"] == "bias frames (0 ms, 6 frames)"
    assert s["bias_counts"] == pytest.approx(BIAS, abs=0.2)  # mean of a 3-count FPN, 6400 px
    # the bias frames' temporal variance less the 1/12 count^2 of rounding: s_r [counts]
    assert s["read_noise_counts"] == pytest.approx(RN, rel=0.02)
    assert s["bias_frames"]["n_frames"] == 6
    # the per-pixel bias (FPN 3 counts) is removed pixel by pixel: the PRNU map is the
    # planted 1 % gain pattern, not the bias pattern (0.1 percentage point)
    assert s["prnu_percent"] == pytest.approx(100 * np.std(prnu), abs=0.1)


def test_linear_window_spans_every_level_below_saturation(full_range):
    """A perfectly linear sensor: the window (raw counts, bias included) runs from the lowest
    level to the last level below the clip (levels 203 counts apart, 4095 the clip)."""
    res, raw, _ = full_range
    lo, hi = res.summary()["linear_window_counts"]
    unclipped = [r for r in raw if r < 4000]
    assert lo == pytest.approx(raw[0], abs=5)  # the lowest level: 243 counts
    assert hi == pytest.approx(unclipped[-1], abs=5)  # the last unclipped level: 3892 counts
    assert hi - lo > 0.85 * 4095


def test_gain_over_the_whole_range(full_range):
    res, _, _ = full_range
    s = res.summary()
    assert s["gain_e_per_count"] == pytest.approx(1 / G, rel=0.02)
    assert s["gain_rel_se"] < 0.01
    assert s["warnings"] == []
    # the ADC clips (4055 net) before the well fills (4106 counts): saturation at the clip
    assert 3850 <= s["saturation_counts"] <= 4056


@pytest.mark.parametrize("seed", [0, 1])
def test_gain_within_3_percent_below_15_percent_of_full_scale(seed):
    """A series that stays below 15 % of full scale: the slope over what is given, and a
    warning. 12 levels; the slope's standard error here is about 0.7 %, so 3 % is 4 sigma."""
    times, stacks, _ = _series(0.14, 12, seed=seed)
    s = characterise_flats(levels_from_arrays(times, stacks), full_scale=4095).summary()
    assert s["gain_e_per_count"] == pytest.approx(1 / G, rel=0.03)
    assert s["gain_rel_se"] < 0.0075
    assert s["read_noise_counts"] == pytest.approx(RN, rel=0.02)
    assert len(s["warnings"]) == 1 and s["warnings"][0].startswith("short range")
    assert re.search(r"reach 61[34] counts \(15 % of full scale\)", s["warnings"][0])  # + bias
    # the window is the whole series: the lowest level to the top one (574 + 40 counts)
    lo, hi = s["linear_window_counts"]
    assert hi == pytest.approx(0.14 * 4095 + BIAS, rel=0.02)
    assert lo < 0.2 * hi


def test_bias_frames_in_a_linearity_series():
    times, stacks, _ = _series(0.9, 6, shape=(40, 40), reps=3, fpn=3.0)
    smp = series_samples(levels_from_arrays(times, stacks), full_scale=4095, n_samples=800)
    assert 0.0 not in smp.times_s  # bias frames are never an exposure pair
    assert smp.offset_counts == pytest.approx(BIAS, abs=0.3)
    # net signal of the first level: its expected electrons times the gain, within 5 sigma of
    # the sample mean (1 % PRNU, shot noise of 3 frames, the bias frames' read noise)
    expect = G * RATE * smp.times_s[0]
    sd = np.sqrt((0.01 * expect) ** 2 + (G * expect + RN**2) / 3 + RN**2 / 3) / np.sqrt(800)
    assert np.mean(smp.samples[0]) == pytest.approx(expect, abs=5 * sd)


def test_lab_folder_with_bias_frames(tmp_path):
    for ms in (0, 2.5):
        for r in range(2):
            write_lab_frame(tmp_path, ms, r, np.full((4, 6), 40 + 10 * ms, np.uint16))
    s = open_lab_series(tmp_path)
    assert s.exposures_s == [0.0, 0.0025]
    assert [f.path.name for f in s.bias_frames] == ["0ms_00.png", "0ms_01.png"]
    first = next(iter(s.levels()))
    assert first.exposure_s == 0.0 and len(list(first.frames)) == 2
