"""Station, plant and ceilometer truth from ray-traced cloud shadows (seed eq. 6.2, fig. 6.9)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from skycast.twin.generate import sensor_records
from skycast.twin.irradiance import (
    ceilometer_base_m,
    ground_irradiance,
    plant_power_w,
    polygon_samples,
    shadow_points,
    sun_ray_optical_depth,
)
from skycast.twin.world import TwinWorld

from .conftest import LAYER, NOON, make_scene


def test_shadow_offset_eq_6_2():
    # at 45 deg zenith, 1 km of height moves the shadow 1 km away from the sun (TWIN-NOTES)
    xs = shadow_points(np.array([[10.0, 20.0, 100.0]]), 1100.0, 45.0, 90.0)
    np.testing.assert_allclose(xs, [[1010.0, 20.0]], atol=1e-9)
    xs = shadow_points(np.array([[0.0, 0.0]]), 1000.0, 30.0, 180.0)
    np.testing.assert_allclose(xs, [[0.0, -1000 * np.tan(np.radians(30))]], atol=1e-9)


def test_shadows_move_at_layer_velocity():
    sc = make_scene([{**LAYER, "evolution_timescale_s": 1e12}])
    world = TwinWorld(sc)
    s0 = world.state(NOON)
    dt = 90.0
    # same sun, clouds 90 s later: the shadow field is the same, displaced by (u, v) dt
    s1 = dataclasses.replace(s0, layers=world.layer_snapshots(s0.time + pd.Timedelta(seconds=dt)))
    pts = np.random.default_rng(0).uniform(-2000, 2000, (300, 3)) * [1, 1, 0]
    u, v = sc.layers[0].velocity_ms
    moved = pts + [u * dt, v * dt, 0.0]
    k0 = ground_irradiance(pts, s0)["kt"].to_numpy()
    k1 = ground_irradiance(moved, s1)["kt"].to_numpy()
    np.testing.assert_allclose(k1, k0, atol=1e-4)
    assert k0.std() > 0.1


def test_ghi_drops_under_the_truth_shadow():
    sc = make_scene([LAYER])
    st = TwinWorld(sc).state(NOON)
    pts = np.random.default_rng(1).uniform(-3000, 3000, (2000, 3)) * [1, 1, 0]
    g = ground_irradiance(pts, st)
    tau = sun_ray_optical_depth(pts, st.layers, st.sun_zenith_deg, st.sun_azimuth_deg)
    shaded, sunny = tau > 8, tau == 0
    assert shaded.sum() > 100 and sunny.sum() > 100
    assert g["kt"][shaded].max() < 0.55
    assert g["kt"][sunny].min() > 0.97
    assert g["ghi"][sunny].mean() > 2 * g["ghi"][shaded].mean()
    assert g["kt"].max() < 1.35  # cloud enhancement bounded (seed fig. 6.9: up to ~1.3)


def test_clear_sky_index_histogram_is_bimodal():
    sc = make_scene([{**LAYER, "cover_fraction": 0.35}])
    world = TwinWorld(sc)
    times = pd.date_range("2024-05-01T16:00Z", "2024-05-01T23:00Z", freq="2min")
    sol = world.solar_and_clearsky(times)
    pts = np.random.default_rng(2).uniform(-2000, 2000, (40, 3)) * [1, 1, 0]
    kt = np.concatenate([ground_irradiance(pts, world.state(t, solar=sol.loc[t]))["kt"]
                         for t in times])
    hist, edges = np.histogram(kt, bins=np.arange(0.0, 1.5, 0.05))
    centres = edges[:-1] + 0.025
    low = centres < 0.7
    clear_peak = centres[~low][np.argmax(hist[~low])]
    cloudy_peak = centres[low][np.argmax(hist[low])]
    assert 0.95 <= clear_peak <= 1.12  # seed fig. 6.9: about 1.05
    assert 0.35 <= cloudy_peak <= 0.5  # seed fig. 6.9: about 0.45
    assert 0.001 < np.mean(kt > 1.15) < 0.2  # some cloud enhancement, not most of the time


def test_plant_power_and_ceilometer():
    clear = make_scene([])
    st = TwinWorld(clear).state(NOON)
    from skycast.twin.scene import TwinPlant

    plant = TwinPlant(id="p", vertices_enu_m=((0, 0), (400, 0), (400, 300), (0, 300)),
                      capacity_w=1e6, tilt_deg=20.0)
    pts = polygon_samples(plant.vertices_enu_m, 50.0)
    assert len(pts) == 48 and pts[:, 0].min() > 0 and pts[:, 1].max() < 300
    p_clear = plant_power_w(plant, st)
    assert 0.7e6 < p_clear <= 1e6
    over = make_scene([{**LAYER, "cover_fraction": 1.0}])
    so = TwinWorld(over).state(NOON)
    assert plant_power_w(plant, so) < 0.5 * p_clear
    assert ceilometer_base_m((0, 0, 0), so.layers) == pytest.approx(1500.0)
    assert np.isnan(ceilometer_base_m((0, 0, 0), st.layers))


def test_sensor_records_layout():
    sc = make_scene([LAYER], stations=[{"id": "s1", "position_enu_m": [0, 0, 0]},
                                       {"id": "s2", "position_enu_m": [500, 0, 0]}],
                    plants=[{"id": "pl", "vertices_enu_m": [[0, 0], [200, 0], [200, 200]],
                             "capacity_w": 5e5}],
                    ceilometers=[{"id": "c1"}])
    world = TwinWorld(sc)
    times = pd.date_range("2024-05-01T19:00Z", periods=6, freq="30s")
    ds = sensor_records(world, times)
    assert ds.sizes == {"time": 6, "station": 4}
    assert ds["ghi"].attrs["standard_name"] == "surface_downwelling_shortwave_flux_in_air"
    assert ds["ghi"].attrs["units"] == "W m-2" and ds["time"].attrs["timezone"] == "UTC"
    assert np.isfinite(ds["ghi"].sel(station=["s1", "s2"])).all()
    assert np.isnan(ds["ghi"].sel(station="pl")).all()
    assert np.isfinite(ds["power"].sel(station="pl")).all()
    noise = (ds["ghi"] - ds["ghi_true"]).sel(station=["s1", "s2"])
    assert 0 < float(np.abs(noise).mean()) < 30


def test_sensor_records_from_point_snapshots_equal_the_full_grid(monkeypatch):
    # the records evaluate the layers only at the stations' and plant's sample points
    # (PointSnapshot); the full grids give the same records
    sc = make_scene([LAYER, {**LAYER, "id": "ci", "base_height_m": 7000.0, "seed": 9,
                             "cover_fraction": 0.6, "optical_depth": 2.0}],
                    stations=[{"id": "s1", "position_enu_m": [0, 0, 0]},
                              {"id": "s2", "position_enu_m": [1500, -700, 20]}],
                    plants=[{"id": "pl", "vertices_enu_m": [[0, 0], [400, 0], [400, 300]],
                             "capacity_w": 5e5}],
                    ceilometers=[{"id": "c1"}])
    world = TwinWorld(sc)
    times = pd.date_range("2024-05-01T18:00Z", periods=40, freq="90s")
    fast = sensor_records(world, times)
    state = TwinWorld.state
    monkeypatch.setattr(TwinWorld, "state", lambda self, t, solar=None, points=False:
                        state(self, t, solar=solar, points=False))
    full = sensor_records(world, times)
    for v in full.data_vars:
        np.testing.assert_allclose(fast[v].values, full[v].values, rtol=1e-6, atol=1e-6,
                                   err_msg=v)
    kt = full["kt_true"].sel(station=["s1", "s2"]).values
    assert kt.min() < 0.7 < 0.97 < kt.max()  # shaded and sunny times both present
