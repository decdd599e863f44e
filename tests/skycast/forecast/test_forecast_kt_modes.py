"""Clear-sky index modes (seed section 6.4, figure 6.9) on densities with known modes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.forecast.kt_modes import DEFAULT_CLEAR_KT, DEFAULT_THICK_KT, kt_modes, kt_modes_at


def _mixture(parts, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(m, s, n) for m, s, n in parts])


def test_clear_thin_thick_modes_recovered():
    # two hours at 1 Hz: 50 % clear at 1.02, 30 % thin cloud at 0.62, 20 % thick at 0.30,
    # plus a cloud-enhancement tail near 1.3 (small: not a mode)
    kt = _mixture([(1.02, 0.02, 3600), (0.62, 0.04, 2160), (0.30, 0.05, 1440),
                   (1.30, 0.05, 150)])
    m = kt_modes(kt)
    assert m.clear_kt == pytest.approx(1.02, abs=0.01)
    assert m.thin_kt == pytest.approx(0.62, abs=0.015)
    assert m.thick_kt == pytest.approx(0.30, abs=0.02)
    assert m.cloud_kt == m.thin_kt  # the higher-density cloud mode is the modal one
    assert set(m.source.values()) == {"density"}
    assert m.cloudy_fraction == pytest.approx(np.mean(kt <= 0.7), abs=1e-12)
    assert len(m.peaks_kt) == 3


def test_bimodal_like_figure_6_9():
    kt = _mixture([(1.05, 0.03, 4000), (0.45, 0.08, 3000)], seed=1)
    m = kt_modes(kt)
    assert (m.clear_kt, m.cloud_kt) == (pytest.approx(1.05, abs=0.01),
                                        pytest.approx(0.45, abs=0.02))
    assert m.thin_kt == m.thick_kt == m.cloud_kt


def test_all_clear_and_all_cloudy_fallbacks():
    clear = _mixture([(0.98, 0.02, 7200)], seed=2)
    m = kt_modes(clear)
    assert m.clear_kt == pytest.approx(0.98, abs=0.01) and m.source["clear"] == "density"
    assert (m.cloud_kt, m.thick_kt) == (DEFAULT_THICK_KT, DEFAULT_THICK_KT)
    assert m.thin_kt == pytest.approx(0.5 * (m.clear_kt + DEFAULT_THICK_KT))
    assert {m.source[k] for k in ("cloud", "thin", "thick")} == {"default"}
    cloudy = _mixture([(0.35, 0.05, 7200)], seed=3)
    c = kt_modes(cloudy)
    assert c.clear_kt == DEFAULT_CLEAR_KT and c.source["clear"] == "default"
    assert c.cloud_kt == pytest.approx(0.35, abs=0.01)
    # with an earlier window the fallbacks are that window's measured modes
    earlier = kt_modes(_mixture([(1.04, 0.02, 3000), (0.5, 0.05, 3000)], seed=4))
    m2 = kt_modes(clear, previous=earlier)
    assert m2.cloud_kt == earlier.cloud_kt and m2.source["cloud"] == "previous"
    c2 = kt_modes(cloudy, previous=earlier)
    assert c2.clear_kt == earlier.clear_kt and c2.source["clear"] == "previous"
    few = kt_modes(clear[:10], previous=earlier)
    assert few.clear_kt == earlier.clear_kt and few.n_samples == 10
    assert set(few.source.values()) == {"previous"}
    none = kt_modes(np.full(50, np.nan))
    assert none.n_samples == 0 and np.isnan(none.cloudy_fraction)
    assert none.clear_kt == DEFAULT_CLEAR_KT


def test_trailing_windows_carry_the_last_measured_modes():
    t = pd.date_range("2020-06-01 08:00", periods=4 * 3600, freq="1s", tz="UTC")
    rng = np.random.default_rng(5)
    kt = np.where(np.arange(t.size) < 7200, np.where(rng.random(t.size) < 0.5, 1.0, 0.4),
                  1.0) + rng.normal(0, 0.02, t.size)
    ms = kt_modes_at(t, kt, t[[7199, t.size - 1]], window_s=7200)
    assert ms[0].cloud_kt == pytest.approx(0.4, abs=0.01)
    assert ms[1].source["cloud"] == "previous"  # the second window is all clear
    assert ms[1].cloud_kt == ms[0].cloud_kt
