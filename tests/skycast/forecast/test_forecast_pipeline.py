"""The ray-trace forecast end to end on the twin's truth, the product cube, and its units.

The twin (skycast.twin) gives a cloud layer with known motion and the true clear-sky index at
ground stations (eq. 6.2 shadows, two-stream transmission, cloud enhancement). Given the true
cloud map and motion, the ray trace (seed chapter 6) must beat persistence (section 7.3.4) at
5 minutes and beyond; the cube's GHI, POA and power must equal pvlib called directly.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.config import TargetPolygon
from skycast.forecast.baselines import ClearSky, get_baseline
from skycast.forecast.cube import forecast_dataset
from skycast.forecast.interface import ForecastInputs, get_method, method_names
from skycast.forecast.raytrace import CloudObservation
from skycast.forecast.targets import (
    ShadowGrid,
    concat_targets,
    point_targets,
    polygon_targets,
)
from skycast.motion.cloudmap import CloudMapGrid

SITE = dict(latitude=32.8801, longitude=-117.234, altitude=120.0)


@pytest.fixture(scope="module")
def twin():
    from skycast.twin.scene import parse_scene
    from skycast.twin.world import TwinWorld

    scene = parse_scene({
        "id": "fc-test", "site": {"id": "s", **SITE}, "cadence_s": 30,
        "cameras": [{"id": "c", "image_size": [64, 64]}],
        "layers": [{"id": "cu", "base_height_m": 1200, "cover_fraction": 0.4,
                    "optical_depth": 14, "velocity_ms": [7.0, 2.0],
                    "evolution_timescale_s": 1e8, "texture_scale_m": 4000,
                    "inner_scale_m": 400, "grid_spacing_m": 50, "grid_size": 256,
                    "seed": 5}],
        "aerosol": {"linke_turbidity": 3.0}})
    world = TwinWorld(scene)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-1000, 1000, 25), rng.uniform(-1000, 1000, 25),
                           np.zeros(25)])
    times = pd.date_range("2014-11-09T17:00Z", "2014-11-09T19:40Z", freq="30s").as_unit("ns")
    from skycast.twin.irradiance import ground_irradiance

    kt = np.empty((times.size, pts.shape[0]))
    for i, t in enumerate(times):
        kt[i] = ground_irradiance(pts, world.state(t))["kt"].to_numpy()
    return world, pts, times, kt


def _cloud_obs(world, t, grid):
    snap = world.state(t).layers[0]
    ee, nn = np.meshgrid(grid.east_m, grid.north_m)
    tau = snap.sample(ee.ravel(), nn.ravel()).reshape(grid.shape)
    cmap = np.where(tau >= 3.6, 2, np.where(tau >= 0.1, 1, 0)).astype(np.uint8)
    return CloudObservation(t, cmap, grid, 1200.0, np.array([7.0, 2.0]), float(np.mean(tau > 0.1)))


def test_raytrace_beats_persistence_on_twin_truth(twin):
    world, pts, times, kt = twin
    targets = point_targets([f"p{i:02d}" for i in range(len(pts))], pts)
    cs = ClearSky(SITE["latitude"], SITE["longitude"], SITE["altitude"], linke_turbidity=3.0)
    issues = times[(times >= "2014-11-09T19:00Z") & (times <= "2014-11-09T19:25Z")][::2]
    grid = CloudMapGrid.covering(1200.0, max_zenith_deg=75.0, n=384)
    clouds = {int(t.value): _cloud_obs(world, t, grid) for t in issues}
    inp = ForecastInputs(issues, times, kt, clouds)
    horizons = np.arange(0, 601, 60.0)
    fc = get_method("raytrace")(inp, targets, horizons, clear_sky=cs)
    per = get_method("persistence")(inp, targets, horizons, clear_sky=cs)
    assert fc.kt.shape == (issues.size, horizons.size, len(pts))
    assert (fc.flags == 0).all()
    # observed kt at the valid times
    pos = np.searchsorted(inp.times, inp.issue_times[:, None] + (horizons * 1e9).astype(int))
    obs = kt[pos]  # (p, q, T)
    mae_fc = np.nanmean(np.abs(fc.kt - obs), axis=(0, 2))
    mae_p = np.nanmean(np.abs(per.kt - obs), axis=(0, 2))
    assert (mae_fc[5:] < 0.8 * mae_p[5:]).all(), (mae_fc, mae_p)
    # the modes of the two hours: a clear mode near 1, a cloud mode well below it
    m = fc.modes[-1]
    assert 0.95 < m.clear_kt < 1.2 and m.thick_kt < 0.6


def test_unknown_sky_fill_on_a_small_map(twin):
    """A map too small for the long horizons (section 6.2's unknown sky): the ``blend`` fill
    (skycast.forecast.fill) beats the seed's persistence fill where the map runs out, equals it
    where the map covers the sun lines, and with no image at all the persistence fill is the
    persistence method."""
    world, pts, times, kt = twin
    targets = point_targets([f"p{i:02d}" for i in range(len(pts))], pts)
    cs = ClearSky(SITE["latitude"], SITE["longitude"], SITE["altitude"], linke_turbidity=3.0)
    issues = times[(times >= "2014-11-09T19:00Z") & (times <= "2014-11-09T19:25Z")]
    grid = CloudMapGrid.covering(1200.0, max_zenith_deg=70.0, n=192)   # about 3.3 km
    clouds = {int(t.value): _cloud_obs(world, t, grid) for t in issues}
    inp = ForecastInputs(issues, times, kt, clouds)
    horizons = np.arange(0, 901, 60.0)
    fc = {f: get_method("raytrace")(inp, targets, horizons, clear_sky=cs, unknown_fill=f)
          for f in ("blend", "persistence")}
    pos = np.searchsorted(inp.times, inp.issue_times[:, None] + (horizons * 1e9).astype(int))
    obs = kt[pos]
    rmse = {f: np.sqrt(np.nanmean((c.kt - obs) ** 2, axis=(0, 2))) for f, c in fc.items()}
    unknown = fc["blend"].fractions[..., 3].mean(axis=(0, 2))
    far = unknown > 0.8
    assert far[-1] and (rmse["blend"][far] < rmse["persistence"][far]).all(), rmse
    near = unknown == 0
    assert near.any(), unknown
    np.testing.assert_allclose(fc["blend"].kt[:, near], fc["persistence"].kt[:, near])
    blind = ForecastInputs(issues, times, kt, {})
    per = get_method("persistence")(blind, targets, horizons, clear_sky=cs)
    none = get_method("raytrace")(blind, targets, horizons, clear_sky=cs,
                                  unknown_fill="persistence")
    np.testing.assert_allclose(none.kt, per.kt)
    with pytest.raises(Exception, match="blend, persistence"):
        get_method("raytrace")(blind, targets, horizons, clear_sky=cs, unknown_fill="mean")


def test_cube_units_against_pvlib(twin):
    import pvlib

    world, pts, times, kt = twin
    sg = ShadowGrid((-600.0, -600.0), 10.0, (120, 120), 0.0)
    plant = TargetPolygon(id="plant", vertices_enu_m=((-200, -200), (200, -200), (200, 200),
                                                      (-200, 200)), capacity_w=2e6,
                          tilt_deg=25, azimuth_deg=180)
    targets = concat_targets(polygon_targets([plant], sg), point_targets(["p00"], pts[:1]))
    cs = ClearSky(SITE["latitude"], SITE["longitude"], SITE["altitude"], linke_turbidity=3.0)
    issues = times[-40::20]
    grid = CloudMapGrid.covering(1200.0, max_zenith_deg=75.0, n=256)
    clouds = {int(t.value): _cloud_obs(world, t, grid) for t in issues}
    hist = np.column_stack([kt.mean(axis=1), kt[:, 0]])
    inp = ForecastInputs(issues, times, hist, clouds)
    horizons = [0.0, 300.0, 600.0]
    fc = get_method("raytrace")(inp, targets, horizons, clear_sky=cs, shadow_grid=sg,
                                snapshot_issues=[0])
    bl = {n: get_method(n)(inp, targets, horizons, clear_sky=cs)
          for n in ("persistence", "smart_persistence")}
    ds = forecast_dataset(fc, inp, targets, horizons, clear_sky=cs, baselines=bl,
                          kt_basis=["power", "ghi"], shadow_grid=sg, dtype=np.float64)
    assert ds["ghi"].dims == ("issue_time", "horizon", "target")
    assert ds["shadow_map"].shape == (1, 3, 120, 120)
    np.testing.assert_allclose(ds["ghi"].values, ds["kt"].values * ds["ghi_clear"].values[
        ..., None], rtol=1e-12)
    # horizontal point target: POA is GHI, no power without capacity
    np.testing.assert_allclose(ds["poa"].sel(target="p00"), ds["ghi"].sel(target="p00"))
    assert np.isnan(ds["power"].sel(target="p00")).all()
    # tilted plant: Boland split + Hay-Davies transposition called directly
    i, k = 1, 1
    t = pd.Timestamp(ds["issue_time"].values[i], tz="UTC") + pd.Timedelta(seconds=300)
    sp = pvlib.solarposition.get_solarposition(pd.DatetimeIndex([t]), SITE["latitude"],
                                               SITE["longitude"], SITE["altitude"],
                                               method="nrel_numpy")
    g = float(ds["ghi"].sel(target="plant").values[i, k])
    dec = pvlib.irradiance.boland(np.array([g]), sp["apparent_zenith"].to_numpy(),
                                  np.array([t.day_of_year]))
    poa = pvlib.irradiance.get_total_irradiance(
        25, 180, sp["apparent_zenith"].to_numpy(), sp["azimuth"].to_numpy(), dec["dni"],
        np.array([g]), dec["dhi"], dni_extra=pvlib.irradiance.get_extra_radiation(t.day_of_year),
        albedo=0.2, model="haydavies")["poa_global"]
    assert float(ds["poa"].sel(target="plant").values[i, k]) == pytest.approx(float(poa[0]),
                                                                              rel=1e-6)
    # power on the power basis: kt times PVWatts of the clear-sky POA
    assert np.isfinite(ds["power"].sel(target="plant")).all()
    assert (ds["power"].sel(target="plant") <= 2e6).all()
    # the registry's persistence equals the verification baseline on the same GHI
    ghi_hist = hist[:, 1] * cs.ghi(times)
    ref = get_baseline("persistence")(times, ghi_hist, issues, horizons, clear_sky=cs)
    np.testing.assert_allclose(ds["ghi_persistence"].sel(target="p00").values,
                               ref["ghi"].values, rtol=1e-9)
    assert set(method_names()) == {"raytrace", "persistence", "smart_persistence",
                                   "window_mean_kt", "statistics"}


def test_inputs_refuse_duplicates_and_bad_shapes():
    from skycast.errors import BadInputError

    t = pd.date_range("2014-11-09T18:00Z", periods=5, freq="30s").as_unit("ns").asi8
    with pytest.raises(BadInputError, match="duplicate issue times"):
        ForecastInputs(np.array([t[0], t[0]]), t, np.ones(5))
    with pytest.raises(BadInputError, match="decreasing measurement times"):
        ForecastInputs(t[:1], t[::-1], np.ones(5))
    with pytest.raises(BadInputError, match="3 kt rows for 5"):
        ForecastInputs(t[:1], t, np.ones(3))
