"""Persistence, metrics and clear-sky index modes on real recorded irradiance.

Data (../shared/data/irradiance, read through ``skycast.storage.sensors.read_sensor_file``):

- NOAA SURFRAD Alamosa, 2016-01-01, 1 min (pvlib-python tests/data, BSD-3-Clause): a clear day;
- ARM SGP SIRS C1 2004-01-01 (broken cloud) and E13 2019-01-01 (overcast), 1 min
  (ARM-DOE/arm-test-data, MIT; SGP is where two of the seed's imagers stood);
- UO SRML Eugene, 2018-01-01, 1 min (pvlib tests/data): overcast; station position from the
  SRML station list (44.0467 N, 123.0743 W, 150 m);
- HOPE-Melpitz, 2013-09-08 09:15-10:15 UTC, 50 pyranometers at 1 Hz, broken cumulus (Macke et
  al. 2017; solarspatialtools demos, BSD-3-Clause).

Each check compares skycast with an independent computation (pandas rolling windows, pvlib
called directly, numpy and scipy.stats, the Solar Forecast Arbiter's formulas, an exact
Gaussian KDE) or with the seed (table 6.3: persistence errors on clear days of 0.9-2.2 % of the
mean; figure 6.11: persistence error grows with horizon). The kt-mode settings are the seed's
a-priori values: none of these days was used to choose them.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pvlib
import pytest
import scipy.stats as st
import xarray as xr

from skycast.forecast.baselines import ClearSky, persistence, smart_persistence
from skycast.forecast.kt_modes import kt_modes
from skycast.storage.sensors import read_sensor_file
from skycast.verify.accumulate import records
from skycast.verify.cube import verify_cube

pytestmark = pytest.mark.data

DAYS = {  # file: (site, latitude, longitude, altitude, condition)
    "pvlib-tests/surfrad-slv16001.dat": ("alamosa", 37.70, -105.92, 2317.0, "clear"),
    "arm/sgpsirsC1.b1.20040101.000000.cdf": ("sgp-c1", 36.605, -97.485, 318.0, "broken"),
    "arm/sgpsirsE13.b1.20190101.000000.cdf": ("sgp-e13", 36.605, -97.485, 318.0, "overcast"),
    "pvlib-tests/SRML-day-EUPO1801.txt": ("eugene", 44.0467, -123.0743, 150.0, "overcast"),
}
HOPE = "hope-melpitz/hope_melpitz_1s.h5"
HOPE_SITE = (51.525, 12.93, 87.0)
HORIZONS_1MIN = np.arange(60, 901, 60)


def _day(shared_data, name):
    ds = read_sensor_file(shared_data / "irradiance" / name, skip_bad=True)
    return ds.isel(station=0)["ghi"]


def _pvlib_clear(times, lat, lon, alt):
    loc = pvlib.location.Location(lat, lon, altitude=alt)
    idx = pd.DatetimeIndex(times).tz_localize("UTC")
    return loc.get_clearsky(idx, model="ineichen", perez_enhancement=True)["ghi"].to_numpy()


def _pvlib_zenith(times, lat, lon, alt):
    idx = pd.DatetimeIndex(times).tz_localize("UTC")
    return pvlib.solarposition.get_solarposition(idx, lat, lon, altitude=alt,
                                                 method="nrel_numpy")["apparent_zenith"]


@pytest.mark.parametrize("name", sorted(DAYS))
def test_persistence_and_metrics_on_one_minute_days(shared_data, name):
    site, lat, lon, alt, cond = DAYS[name]
    ghi = _day(shared_data, name)
    t = ghi["time"].values
    zen = _pvlib_zenith(t, lat, lon, alt).to_numpy()
    issue = t[(zen < 80)][::3]
    cs = ClearSky(lat, lon, alt)
    fc = persistence(t, ghi.values, issue, HORIZONS_1MIN, clear_sky=cs)
    ref = smart_persistence(t, ghi.values, issue, HORIZONS_1MIN, clear_sky=cs)
    # independent persistence: pandas' time-based rolling mean over (t - 60 s, t]
    csk = _pvlib_clear(t, lat, lon, alt)
    day = csk >= 20
    kt = pd.Series(np.divide(ghi.values, csk, out=np.full(csk.shape, np.nan), where=day),
                   index=pd.DatetimeIndex(t))
    k_ref = kt.rolling("60s", closed="right").mean().reindex(pd.DatetimeIndex(issue)).to_numpy()
    np.testing.assert_allclose(fc["kt"].values, k_ref, rtol=1e-9, equal_nan=True)
    valid = issue[:, None] + (HORIZONS_1MIN * 10**9).astype("timedelta64[ns]")[None, :]
    cs_valid = _pvlib_clear(valid.ravel(), lat, lon, alt).reshape(valid.shape)
    np.testing.assert_allclose(fc["ghi"].values, k_ref[:, None] * cs_valid, rtol=1e-9,
                               equal_nan=True)
    # verification through the cube path, in blocks merged on Dask, against numpy / scipy
    fc["ref"] = ref["ghi"]
    res, counts = verify_cube(fc, ghi, reference="ref", zenith_site=(lat, lon, alt),
                              metrics=("errors", "pearson", "spearman", "dispersion"),
                              block=37)
    obs_s = pd.Series(ghi.values, index=pd.DatetimeIndex(t))
    for rec in records(res):
        h = rec["horizon_s"]
        j = list(HORIZONS_1MIN).index(h)
        tv = valid[:, j]
        o = obs_s.reindex(pd.DatetimeIndex(tv)).to_numpy()
        f, r = fc["ghi"].values[:, j], fc["ref"].values[:, j]
        day = _pvlib_zenith(tv, lat, lon, alt).to_numpy() < 80
        use = day & np.isfinite(o) & np.isfinite(f) & np.isfinite(r)
        o, f, r = o[use], f[use], r[use]
        assert rec["n"] == use.sum() > 30
        assert rec["mae"] == pytest.approx(np.mean(np.abs(f - o)), rel=1e-9)
        assert rec["rmse"] == pytest.approx(math.sqrt(np.mean((f - o) ** 2)), rel=1e-9)
        assert rec["mbe"] == pytest.approx(np.mean(f - o), rel=1e-9, abs=1e-9)
        assert rec["nmae"] == pytest.approx(np.mean(np.abs(f - o)) / o.mean(), rel=1e-9)
        assert rec["skill"] == pytest.approx(
            1 - math.sqrt(np.mean((f - o) ** 2)) / math.sqrt(np.mean((r - o) ** 2)), rel=1e-9)
        assert rec["pearson"] == pytest.approx(st.pearsonr(f, o).statistic, rel=1e-9)
        assert rec["spearman"] == pytest.approx(st.spearmanr(f, o).statistic, rel=1e-9)
    if cond == "clear":
        # table 6.3: persistence MAE on the seed's clear days was 0.9-2.2 % of mean power
        # at 5-15 min; the clear Alamosa day must be of that order (below 3 %)
        for rec in records(res):
            if rec["horizon_s"] in (300, 600, 900):
                assert rec["nmae"] < 0.03, rec


def hope_persistence(data_dir):
    """Persistence on HOPE-Melpitz issued every 30 s to 15 min, verified against 30 s centred
    means through the cube path (also printed by docs/verify_real_days.py):
    ``(ds, issue, horizons_s, forecast, metrics)``."""
    ds = read_sensor_file(data_dir / "irradiance" / HOPE)
    t = ds["time"].values
    issue = t[60:2700:30]
    h = np.arange(0, 901, 30)
    cs = ClearSky(*HOPE_SITE)
    stations = [str(s) for s in ds["station"].values]
    fc = persistence(t, ds["ghi"].values, issue, h, clear_sky=cs, targets=stations)
    obs = ds["ghi"].rename(station="target")
    res, _ = verify_cube(fc, obs, observed_average_s=30, zenith_site=HOPE_SITE,
                         metrics=("errors", "pearson"), block=16)
    return ds, issue, h, fc, res


def test_persistence_error_grows_with_horizon_on_hope_melpitz(shared_data):
    """1 Hz network, persistence issued every 30 s, observations 30 s centred averages
    (section 6.5.2.1). The seed's figure 6.11: persistence error increases with horizon."""
    ds, issue, h, fc, res = hope_persistence(shared_data)
    t = ds["time"].values
    rmse = res["rmse"].sel(sky_condition="all").values
    assert (np.diff(rmse[:11]) > 0).all()  # 0 .. 5 min
    assert (rmse[1:] > rmse[0]).all()
    # independent check of one horizon: 30 s centred means by slicing, numpy errors
    j = 10
    ghi = ds["ghi"].values
    errs = []
    for i, ti in enumerate(issue):
        tv = ti + np.timedelta64(int(h[j]), "s")
        w = (t >= tv - np.timedelta64(15, "s")) & (t < tv + np.timedelta64(15, "s"))
        errs.append(fc["ghi"].values[i, j, :] - ghi[w].mean(axis=0))
    e = np.concatenate(errs)
    assert res["rmse"].values[j, 0] == pytest.approx(math.sqrt(np.mean(e ** 2)), rel=1e-9)
    assert res["n"].values[j, 0] == e.size


def _kde_mode(kt, lo, hi, bandwidth=0.025):
    """The highest local maximum in (lo, hi] of an exact Gaussian KDE (scipy) of kt with the
    same kernel width."""
    kt = kt[np.isfinite(kt)]
    kde = st.gaussian_kde(kt, bw_method=bandwidth / np.std(kt, ddof=1))
    g = np.arange(0.0, 2.0, 0.001)
    d = kde(g)
    peak = np.r_[False, (d[1:-1] > d[:-2]) & (d[1:-1] >= d[2:]), False] & (g > lo) & (g <= hi)
    return float(g[peak][np.argmax(d[peak])])


@pytest.mark.parametrize("name", sorted(DAYS))
def test_kt_modes_on_one_minute_days(shared_data, name):
    site, lat, lon, alt, cond = DAYS[name]
    ghi = _day(shared_data, name)
    t = ghi["time"].values
    csk = _pvlib_clear(t, lat, lon, alt)
    zen = _pvlib_zenith(t, lat, lon, alt).to_numpy()
    sel = (zen < 80) & (csk >= 20)
    kt = ghi.values[sel] / csk[sel]
    m = kt_modes(kt)
    if cond == "clear":
        assert m.source["clear"] == "density" and m.source["cloud"] == "default"
        assert m.clear_kt == pytest.approx(_kde_mode(kt, 0.7, 2.0), abs=0.01)
        assert abs(m.clear_kt - 1.0) < 0.05  # the clear-sky model is right on a clear day
    if cond == "overcast":
        assert m.source["clear"] == "default" and m.cloudy_fraction > 0.9
        assert m.cloud_kt == pytest.approx(_kde_mode(kt, 0.0, 0.7), abs=0.01)
    if cond == "broken":
        assert m.source["cloud"] == "density"
        assert m.cloud_kt == pytest.approx(_kde_mode(kt, 0.0, 0.7), abs=0.01)


def test_kt_modes_on_hope_melpitz(shared_data):
    ds = read_sensor_file(shared_data / "irradiance" / HOPE)
    t = ds["time"].values
    csk = _pvlib_clear(t, *HOPE_SITE)
    kt = ds["ghi"].values / csk[:, None]
    for j in (0, 17, 33, 49):  # single stations, 3601 samples each
        m = kt_modes(kt[:, j])
        assert set(m.source.values()) == {"density"}
        assert m.clear_kt == pytest.approx(_kde_mode(kt[:, j], 0.7, 1.2), abs=0.01)
        assert m.cloud_kt == pytest.approx(_kde_mode(kt[:, j], 0.0, 0.7), abs=0.01)
        assert m.cloud_kt < m.clear_kt - 0.15


def test_different_time_grids_are_an_error(shared_data):
    ghi = _day(shared_data, "arm/sgpsirsC1.b1.20040101.000000.cdf")
    t = ghi["time"].values
    cs = ClearSky(36.605, -97.485, 318.0)
    issue = t[900:960] + np.timedelta64(30, "s")  # issued on the half minute
    fc = persistence(t, ghi.values, issue, [60, 120], clear_sky=cs)
    from skycast.errors import BadInputError

    with pytest.raises(BadInputError, match="different time grids"):
        verify_cube(fc, ghi, metrics=("errors",))
    res, _ = verify_cube(fc, ghi, metrics=("errors",), observed_average_s=60)
    assert (res["n"].values > 0).all()
    # a forecast cube with a repeated issue time would count samples twice
    dup = fc.isel(issue_time=[0, 1, 1, 2])
    with pytest.raises(BadInputError, match="duplicate issue_time at positions 1 and 2"):
        verify_cube(dup, ghi, metrics=("errors",), observed_average_s=60)
    # a forecast past the end of the record: counted, not zero
    late = persistence(t, ghi.values, t[-5:], [60, 600], clear_sky=cs)
    res2, counts = verify_cube(late, xr.DataArray(ghi.values, dims="time",
                                                  coords={"time": t}), metrics=("errors",))
    assert counts.n_outside_observations > 0
    assert (res2["n"].values + res2["n_missing"].values == 5).all()
