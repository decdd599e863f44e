"""Baselines (seed section 6.5.2.1) and the clear-sky model (section 6.4) on constructed series."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.errors import BadInputError
from skycast.forecast.baselines import (
    BASELINES,
    ClearSky,
    clear_sky_ghi,
    clear_sky_index,
    get_baseline,
    persistence,
    smart_persistence,
    window_mean_kt,
)
from skycast.forecast.series import window_mean

SITE = ClearSky(32.8722, -117.2410, 145.0)  # the UCSD sky imager (section 7.3.2)
DAY = pd.date_range("2012-11-08 17:00", "2012-11-08 21:00", freq="1s", tz="UTC")


def seed_ineichen(cos_zenith, airmass, tl, alt, i0):
    """Section 6.4's formula; the seed prints fh2 = exp(-alt/8000), Ineichen and Perez (2002,
    eq. 8) have exp(-alt/1250) (the seed's exp(-alt/8000) twice is a typo)."""
    a1 = 5.09e-5 * alt + 0.868
    a2 = 3.92e-5 * alt + 0.0387
    fh1, fh2 = np.exp(-alt / 8000), np.exp(-alt / 1250)
    return a1 * i0 * cos_zenith * np.exp(-a2 * airmass * (fh1 + fh2 * (tl - 1))) * np.exp(
        0.01 * airmass ** 1.8)


def test_clear_sky_is_the_seed_formula():
    import pvlib

    t = pd.date_range("2012-11-08 16:00", "2012-11-08 23:00", freq="10min", tz="UTC")
    ghi = clear_sky_ghi(t, latitude_deg=SITE.latitude_deg, longitude_deg=SITE.longitude_deg,
                        altitude_m=SITE.altitude_m, linke_turbidity=3.0)
    loc = pvlib.location.Location(SITE.latitude_deg, SITE.longitude_deg,
                                  altitude=SITE.altitude_m)
    sp = loc.get_solarposition(t)
    am = loc.get_airmass(t, solar_position=sp)["airmass_absolute"].to_numpy()
    i0 = pvlib.irradiance.get_extra_radiation(t).to_numpy()
    cz = np.cos(np.radians(sp["apparent_zenith"].to_numpy()))
    ref = seed_ineichen(cz, am, 3.0, SITE.altitude_m, i0)
    day = cz > 0.05
    np.testing.assert_allclose(ghi[day], ref[day], rtol=1e-9)
    assert (ghi[~day] < 50).all()
    # the climatological Linke turbidity is used when none is given
    clim = clear_sky_ghi(t, latitude_deg=SITE.latitude_deg, longitude_deg=SITE.longitude_deg,
                         altitude_m=SITE.altitude_m)
    assert np.isfinite(clim).all() and clim.max() > 300


def _kt_series(kt_fn):
    cs = SITE.ghi(DAY)
    kt = kt_fn(np.arange(DAY.size))
    return cs, kt, cs * kt


def test_persistence_carries_the_last_minute_kt_with_the_clear_sky():
    cs, kt, ghi = _kt_series(lambda i: 0.5 + 0.4 * (np.sin(i / 200.0) > 0))
    issue = DAY[3600:3600 + 10 * 30:30]
    out = persistence(DAY, ghi, issue, [0, 30, 300, 900], clear_sky=SITE)
    assert out["ghi"].dims == ("issue_time", "horizon")
    hs = [0, 30, 300, 900]
    valid = pd.DatetimeIndex([t + pd.Timedelta(seconds=h) for t in issue for h in hs])
    cs_valid = SITE.ghi(valid).reshape(len(issue), len(hs))
    for i, t in enumerate(issue):
        win = (DAY > t - pd.Timedelta("60s")) & (DAY <= t)  # (t - 60 s, t]
        k = kt[win].mean()
        assert out["kt"].values[i] == pytest.approx(k, rel=1e-9)
        np.testing.assert_allclose(out["ghi"].values[i], k * cs_valid[i], rtol=1e-9)
    assert out.attrs["baseline"] == "persistence"


def test_smart_persistence_and_window_mean():
    cs, kt, ghi = _kt_series(lambda i: 0.3 + 0.6 * (i % 97 < 50))
    ghi = ghi.copy()
    ghi[5000:5010] = np.nan
    issue = DAY[[4000, 5005, 5009]]
    sp = smart_persistence(DAY, ghi, issue, [60], clear_sky=SITE)
    assert sp["kt"].values[0] == pytest.approx(kt[4000], rel=1e-12)
    # a gap: the latest finite sample (4999) is 6 and 10 s old, within max_age_s
    assert sp["kt"].values[1] == pytest.approx(kt[4999], rel=1e-12)
    old = smart_persistence(DAY, ghi, issue, [60], clear_sky=SITE, max_age_s=5)
    assert np.isnan(old["kt"].values[1]) and np.isnan(old["kt"].values[2])
    wm = window_mean_kt(DAY, ghi, issue[:1], [0], clear_sky=SITE)
    win = (DAY > issue[0] - pd.Timedelta("2h")) & (DAY <= issue[0]) & np.isfinite(ghi)
    assert wm["kt"].values[0] == pytest.approx(kt[win].mean(), rel=1e-9)


def test_targets_and_no_data_is_nan_not_zero():
    _, kt, ghi = _kt_series(lambda i: np.full(i.size, 0.8))
    two = np.column_stack([ghi, 0.5 * ghi])
    two[:, 1][3000:3700] = np.nan
    issue = DAY[[3650, 4000]]
    out = persistence(DAY, two, issue, [0, 60], clear_sky=SITE, targets=["a", "b"])
    assert out["ghi"].dims == ("issue_time", "horizon", "target")
    assert out["kt"].sel(target="a").values == pytest.approx([0.8, 0.8])
    assert np.isnan(out["kt"].sel(target="b").values[0])
    assert out["kt"].sel(target="b").values[1] == pytest.approx(0.4)
    # before sunrise kt is undefined, and so is the forecast
    night = pd.date_range("2012-11-08 10:00", periods=120, freq="1s", tz="UTC")
    nout = persistence(night, np.zeros(120), night[-1:], [0], clear_sky=SITE)
    assert np.isnan(nout["ghi"].values).all()
    assert np.isnan(clear_sky_index([0.0], [5.0])).all()


def test_registry_and_bad_input():
    assert set(BASELINES.names()) == {"persistence", "smart_persistence", "window_mean_kt"}
    assert get_baseline("persistence") is persistence
    with pytest.raises(BadInputError, match="timezone-aware"):
        persistence(DAY.tz_localize(None).astype(object), np.ones(DAY.size), DAY[:1], [0],
                    clear_sky=SITE)
    with pytest.raises(BadInputError, match="strictly increasing"):
        window_mean(DAY[::-1], np.ones(DAY.size), DAY[:1], window_s=60)
    with pytest.raises(BadInputError, match="values for"):
        persistence(DAY, np.ones(10), DAY[:1], [0], clear_sky=SITE)
    with pytest.raises(BadInputError, match="horizons"):
        persistence(DAY, np.ones(DAY.size), DAY[:1], [-30], clear_sky=SITE)


def test_window_mean_centred_and_trailing():
    t = pd.date_range("2020-01-01", periods=100, freq="1s", tz="UTC")
    v = np.arange(100.0)
    v[50] = np.nan
    at = t[[20, 50, 99]]
    tr = window_mean(t, v, at, window_s=10)
    assert tr[0] == pytest.approx(np.mean(v[11:21]))
    assert tr[1] == pytest.approx(np.nanmean(v[41:51]))
    ce = window_mean(t, v, at, window_s=10, align="centred")
    assert ce[0] == pytest.approx(np.mean(v[15:25]))  # [t - 5 s, t + 5 s)
    assert ce[2] == pytest.approx(np.mean(v[94:100]))  # the record ends inside the window
    assert np.isnan(window_mean(t, v, t[[50]], window_s=1)).all()


def test_power_clear_sky_index_and_its_guard():
    from skycast.forecast.baselines import power_clear_sky_index

    ref = np.array([0.0, 1.0, 10.0, 100.0, np.nan])
    p = np.array([0.0, 0.5, 5.0, 80.0, 1.0])
    k = power_clear_sky_index(p, ref)
    assert np.isnan(k[[0, 1, 4]]).all()  # 1 is 1 % of the maximum: below the 2 % guard
    np.testing.assert_allclose(k[2:4], [0.5, 0.8])
    assert np.isnan(power_clear_sky_index([1.0], [np.nan])).all()
