"""Acceptance on real recorded data (seed appendix A checks).

HOPE-Melpitz: 50 pyranometers at 1 Hz, 2013-09-08 09:15-10:15 UTC (Macke et al. 2017, ACP 17,
4887, doi:10.5194/acp-17-4887-2017; redistributed in jranalli/solarspatialtools, BSD-3-Clause).
PV plant: 221 combiner boxes at 10 s (jranalli/solarspatialtools demos/data, BSD-3-Clause).
"""

from __future__ import annotations

import numpy as np
import pytest

from skycast.siting.optimize import compare_fronts, grid_front, nsga2_front
from skycast.siting.study import prepare, site_power
from skycast.storage.siting_io import load_siting_config, read_sensors

pytestmark = pytest.mark.data


@pytest.fixture(scope="module")
def melpitz4(shared_data, configs_dir, monkeypatch_module):
    monkeypatch_module.setenv("SKYCAST_SHARED_DATA", str(shared_data))
    cfg = load_siting_config(configs_dir / "siting" / "hope-melpitz.yaml")
    return cfg, prepare(site_power(read_sensors(cfg), cfg), cfg)


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_nsga2_front_matches_exhaustive_one_percent_grid(melpitz4):
    """4 sites, 1 % steps (176 851 allocations): within 1 % in ramp at equal energy."""
    cfg, prep = melpitz4
    gf, E, R = grid_front(prep.data, 99.0, steps=100)
    assert E.size == 176_851
    f = nsga2_front(prep.data, (99.0,), population=100, generations=200, seed=1)
    # no NSGA-II member is beaten by more than 1 % by a grid allocation with >= its energy
    assert np.nanmax(compare_fronts(f, gf)) <= 0.01
    # and no grid front member beats every NSGA-II member with >= its energy by more than 1 %
    assert np.nanmin(compare_fronts(gf, f)) >= -0.01
    # the front reaches the max-energy single site
    assert f.energy_kwh.max() == pytest.approx(prep.data.site_energy_kwh.max(), rel=1e-9)


def test_eq_is_smoother_than_every_single_site_and_ramp_ratios_exceed_one(melpitz4):
    cfg, prep = melpitz4
    d = prep.data
    eq = np.full(4, 0.25)
    for q in (99.0, 99.9, 99.99):
        assert d.ramp(eq, q) < d.ramps.site_percentile(q).min()
    from skycast.siting.ramps import ramp_ratio

    for w in (eq, np.array([0.1, 0.4, 0.4, 0.1]), np.array([0.0, 0.5, 0.5, 0.0])):
        _, rr = ramp_ratio(prep.ramps_kw_per_s, w, 99.0)
        assert np.all(rr[0][w > 0] > 1.0)


def test_power_model_on_measured_ghi_is_plausible(melpitz4):
    cfg, prep = melpitz4
    # one hour of broken cumulus, GHI mostly 300-1000 W m-2: 2 MW gives 0.6-2 MWh per site
    assert np.all((prep.data.site_energy_kwh > 600) & (prep.data.site_energy_kwh < 2000))
    assert prep.ramps_kw_per_s.shape == (3600, 4)
    # 1 s ramps under cumulus reach several % of capacity per second
    assert 40 < np.abs(prep.ramps_kw_per_s).max() < 2000


def test_pv_plant_quadrants(shared_data, configs_dir, monkeypatch):
    monkeypatch.setenv("SKYCAST_SHARED_DATA", str(shared_data))
    cfg = load_siting_config(configs_dir / "siting" / "pv-plant.yaml")
    x = read_sensors(cfg)
    assert x.sizes["station"] == 221 and x.sizes["time"] == 5 * 361
    prep = prepare(site_power(x, cfg), cfg)
    # 5 windows of 361 samples at 10 s: 360 ramps each, none across windows. Window data_b
    # lacks boxes CMB-02-* and CMB-03-* throughout (their quadrant is missing: 360 ramps gone)
    # and data_e lacks two boxes at 3 samples (6 ramps gone)
    assert prep.ramps_kw_per_s.shape == (5 * 360 - 360 - 6, 4)
    d = prep.data
    eq = np.full(4, 0.25)
    for q in (99.0, 99.9):
        assert d.ramp(eq, q) < d.ramps.site_percentile(q).min()
    gf, _, _ = grid_front(d, 99.0, steps=50)
    f = nsga2_front(d, (99.0,), population=60, generations=60, seed=3)
    assert np.nanmax(compare_fronts(f, gf)) <= 0.01


def test_ten_spread_out_pyranometers(shared_data, configs_dir, monkeypatch):
    monkeypatch.setenv("SKYCAST_SHARED_DATA", str(shared_data))
    cfg = load_siting_config(configs_dir / "siting" / "hope-melpitz-10.yaml")
    prep = prepare(site_power(read_sensors(cfg), cfg), cfg)
    d = prep.data
    eq = np.full(10, 0.1)
    for q in (99.0, 99.9):
        assert d.ramp(eq, q) < d.ramps.site_percentile(q).min()
    f = nsga2_front(d, (99.9,), population=60, generations=40, seed=4)
    np.testing.assert_allclose(f.weights.sum(axis=1), 1.0)
    assert f.energy_kwh.max() == pytest.approx(d.site_energy_kwh.max(), rel=1e-9)
    # spreading over ten sites at least halves the 99.9th percentile of the sunniest site
    assert f.ramps_kw_per_s[:, 0].min() < 0.5 * f.ramps_kw_per_s[-1, 0]
    from skycast.siting.ramps import ramp_ratio

    _, rr = ramp_ratio(prep.ramps_kw_per_s, eq, 99.0)
    assert np.all(rr > 1.0)


def test_plane_of_array_transposition_raises_energy_and_ramps(melpitz4):
    """Seed section A.3.2: transposing GHI to the plane of array raises energy and ramps."""
    from skycast.siting.config import SitingConfig, TranspositionConfig

    cfg, prep = melpitz4
    tr = TranspositionConfig(latitude=51.53, longitude=12.93, altitude_m=87.0, tilt_deg=30.0,
                             azimuth_deg=180.0, model="haydavies")
    tilt = cfg.model_copy(update={"power": cfg.power.model_copy(update={"transposition": tr})})
    tilt = SitingConfig.model_validate(tilt.model_dump())
    prep_t = prepare(site_power(read_sensors(tilt), tilt), tilt)
    assert np.all(prep_t.data.site_energy_kwh > prep.data.site_energy_kwh)
    assert np.all(prep_t.data.ramps.site_percentile(99.0) > prep.data.ramps.site_percentile(99.0))
