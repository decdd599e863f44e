"""Shadow ray tracing (seed eqs. 6.2-6.3) and the ray-trace forecast against the twin's truth.

Truth: a twin cloud layer (skycast.twin) frozen in shape and advected at a known velocity. Its
optical depth at issue time, rasterised on the forecast's cloud-map grid, is advected by the
forecast and ray traced from ground points; the twin's own shadow (the optical depth met by
the sun ray at the valid time, skycast.twin.irradiance.sun_ray_optical_depth) must agree
except at cloud edges (one map cell).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.config import TargetPolygon
from skycast.forecast.raytrace import CloudObservation, raytrace_fractions
from skycast.forecast.shadow import (
    class_fractions,
    shadow_classes,
    shadow_map,
    unit_height_offset,
)
from skycast.forecast.targets import (
    FactoredPoints,
    ShadowGrid,
    point_targets,
    points_in_polygon,
    polygon_targets,
)
from skycast.geometry.rays import sun_ray_layer_points
from skycast.motion.cloudmap import CloudMapGrid


def _random_map(grid: CloudMapGrid, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = rng.integers(0, 3, size=grid.shape).astype(np.uint8)
    m[:5] = 255
    return m


def test_unit_offset_is_eq_6_2():
    de, dn = unit_height_offset(60.0, 135.0)
    t = np.tan(np.radians(60.0))
    assert de == pytest.approx(t * np.sin(np.radians(135.0)), abs=1e-12)
    assert dn == pytest.approx(t * np.cos(np.radians(135.0)), abs=1e-12)
    assert np.isnan(unit_height_offset(86.0, 10.0)[0])


@pytest.mark.parametrize("altitude", ["uniform", "dem"])
def test_shadow_map_equals_direct_ray_trace(altitude):
    grid = CloudMapGrid(200, 180, 40.0, 100.0, -50.0)
    cmap = _random_map(grid)
    shape = (60, 70)
    if altitude == "uniform":
        alt = 12.0
    else:
        alt = np.random.default_rng(3).uniform(-20, 80, size=shape)
    sg = ShadowGrid((-900.0, -700.0), 25.0, shape, alt)
    sm = shadow_map(cmap, grid, 1500.0, sg, 48.0, 200.0)
    ee, nn = np.meshgrid(sg.east_m, sg.north_m)
    up = np.broadcast_to(np.asarray(alt, float), shape)
    direct = shadow_classes(cmap, grid, 1500.0, np.stack([ee, nn, up], -1).reshape(-1, 3),
                            48.0, 200.0).reshape(shape)
    # cells whose crossing falls exactly half-way between map cells may round differently
    assert np.mean(sm == direct) > 0.999


def test_ground_above_layer_and_low_sun_are_unknown():
    grid = CloudMapGrid(64, 64, 50.0)
    cmap = np.zeros(grid.shape, np.uint8)
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2000.0]])
    out = shadow_classes(cmap, grid, 1000.0, pts, 30.0, 180.0)
    assert out.tolist() == [0, 255]
    assert shadow_classes(cmap, grid, 1000.0, pts[:1], 87.0, 180.0).tolist() == [255]
    sg = ShadowGrid((0.0, 0.0), 10.0, (8, 8), 1500.0)
    assert (shadow_map(cmap, grid, 1000.0, sg, 30.0, 180.0) == 255).all()


def test_polygon_targets_and_fractions():
    sg = ShadowGrid((-100.0, -100.0), 10.0, (20, 20), 0.0)
    sq = TargetPolygon(id="sq", vertices_enu_m=((-50, -50), (50, -50), (50, 50), (-50, 50)))
    tri = TargetPolygon(id="tri", vertices_enu_m=((0, 0), (90, 0), (0, 90)), capacity_w=1e6,
                        tilt_deg=20)
    t = polygon_targets([sq, tri], sg)
    assert t.ids == ("sq", "tri")
    assert t.counts[0] == 100  # 10 x 10 cell centres inside the square
    # triangle: cell centres (5+10i, 5+10j) with x + y < 90
    assert t.counts[1] == sum(1 for i in range(9) for j in range(9) if 10 * (i + j) + 10 < 90)
    cls = np.zeros(t.n_points, np.uint8)
    cls[t.index == 0] = np.where(np.arange(100) < 25, 2, 0)
    fr = class_fractions(cls, t)
    np.testing.assert_allclose(fr[0], [0.75, 0.0, 0.25, 0.0])
    np.testing.assert_allclose(fr[1], [1.0, 0.0, 0.0, 0.0])
    assert points_in_polygon(np.array([0.0, 200.0]), np.array([0.0, 0.0]),
                             sq.vertices_enu_m).tolist() == [True, False]


def _twin_layer(velocity=(8.0, -3.0), height=1200.0):
    from skycast.twin.clouds import LayerField
    from skycast.twin.scene import CloudLayer

    lay = CloudLayer(id="cu", base_height_m=height, cover_fraction=0.4, optical_depth=12,
                     velocity_ms=velocity, evolution_timescale_s=1e9, texture_scale_m=3000,
                     inner_scale_m=300, grid_spacing_m=25, grid_size=512, seed=4)
    return LayerField(lay, 0)


def test_raytrace_forecast_matches_twin_shadows():
    """Frozen twin layer: forecast shadows at 0-15 min agree with the twin's own shadows."""
    field = _twin_layer()
    t0 = 3600.0 * 18
    snap0 = field.snapshot(t0)
    grid = CloudMapGrid.covering(1200.0, max_zenith_deg=75.0, n=384)
    ee, nn = np.meshgrid(grid.east_m, grid.north_m)
    tau0 = snap0.sample(ee.ravel(), nn.ravel()).reshape(grid.shape)
    cmap = np.where(tau0 > 0.1, 2, 0).astype(np.uint8)
    obs = CloudObservation(pd.Timestamp("2014-11-09T18:00Z"), cmap, grid, 1200.0,
                           np.array([8.0, -3.0]))
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-1500, 1500, 400), rng.uniform(-1500, 1500, 400),
                           rng.uniform(0, 60, 400)])
    targets = point_targets([f"p{i}" for i in range(400)], pts)
    horizons = np.arange(0, 901, 150.0)
    zen = np.linspace(50.0, 52.0, horizons.size)
    az = np.linspace(170.0, 175.0, horizons.size)
    sh = raytrace_fractions(obs, targets, horizons, zen, az)
    assert sh.flags == 0
    for k, h in enumerate(horizons):
        snap = field.snapshot(t0 + h)
        e, n = sun_ray_layer_points(pts, 1200.0, zen[k], az[k])
        truth_shaded = snap.sample(e, n) > 0.1
        # away from cloud edges: the same state 1.5 map cells around the crossing
        d = 2.5 * grid.spacing_m  # three nearest-cell look-ups: at most 1.5 cells off
        firm = np.ones(e.shape, bool)
        for de, dn in ((d, 0), (-d, 0), (0, d), (0, -d), (d, d), (d, -d), (-d, d), (-d, -d)):
            firm &= (snap.sample(e + de, n + dn) > 0.1) == truth_shaded
        known = sh.fractions[k, :, 3] == 0
        # the view (75 deg at 1200 m: 4.5 km) holds what arrives within ~5 min at 8.5 m/s;
        # later the upwind sky comes from beyond it and is unknown, never clear
        if h <= 300:
            assert known.mean() > 0.95
        if known.sum() < 40:
            assert h >= 600
            continue
        fc_shaded = sh.fractions[k, :, 2] == 1
        agree = np.mean(fc_shaded[known] == truth_shaded[known])
        assert agree > 0.9, (h, agree)
        sel = known & firm
        assert sel.sum() > 0.5 * known.sum()
        assert np.mean(fc_shaded[sel] == truth_shaded[sel]) > 0.995, h


def test_no_motion_is_unknown_after_the_nowcast():
    grid = CloudMapGrid(64, 64, 50.0)
    obs = CloudObservation(pd.Timestamp("2014-11-09T18:00Z"), np.zeros(grid.shape, np.uint8),
                           grid, 1000.0, np.array([np.nan, np.nan]))
    t = point_targets(["a"], [[0.0, 0.0, 0.0]])
    sh = raytrace_fractions(obs, t, [0.0, 60.0], [40.0, 40.0], [180.0, 180.0])
    assert sh.flags & 2
    np.testing.assert_allclose(sh.fractions[:, 0], [[1, 0, 0, 0], [0, 0, 0, 1]])
    none = raytrace_fractions(None, t, [0.0, 60.0], [40.0, 40.0], [180.0, 180.0])
    assert none.flags == 1 and (none.fractions[..., 3] == 1).all()


def _shadow_classes_from_rays(cloud_map, grid, height_m, points, zen, az):
    """The reference: eq. 6.2 through :func:`skycast.geometry.rays.sun_ray_layer_points` and
    the grid's cells, point by point arrays (what :func:`shadow_classes` computed before it
    took the sun's trigonometry once per call)."""
    from skycast.geometry.rays import sun_ray_layer_points
    from skycast.motion.cloudmap import NOT_SKY

    e, n = sun_ray_layer_points(np.asarray(points, float), height_m, zen, az,
                                max_zenith_deg=85.0)
    col, row = grid.cell_of(e, n)
    with np.errstate(invalid="ignore"):
        ci, ri = np.rint(col), np.rint(row)
        ok = np.isfinite(ci) & np.isfinite(ri) & (ci >= 0) & (ri >= 0) & \
            (ci < grid.n_east) & (ri < grid.n_north)
    out = np.full(ok.shape, NOT_SKY, np.uint8)
    out[ok] = cloud_map[ri[ok].astype(np.int64), ci[ok].astype(np.int64)]
    return out


def test_shadow_classes_equal_the_ray_crossings_point_by_point():
    """Random layers, maps, suns and ground points (some above the layer, some off the map,
    suns down to the horizon, (N, 2) points on the ground): :func:`shadow_classes` gives the
    reference's classes exactly."""
    from skycast.forecast.shadow import shadow_classes
    from skycast.motion.cloudmap import CloudMapGrid

    rng = np.random.default_rng(5)
    for _ in range(400):
        h = float(rng.choice([200.0, 1500.0, 7000.0]) + rng.uniform(-20, 20))
        grid = CloudMapGrid.covering(h, max_zenith_deg=80.0, n=int(rng.choice([64, 256])),
                                     center_enu_m=(rng.uniform(-90, 90), rng.uniform(-90, 90)))
        m = rng.integers(0, 3, grid.shape).astype(np.uint8)
        pts = rng.uniform(-12000, 12000, (800, 3)) * [1.0, 1.0, 0.05 * h / 12000 * 40]
        zen, az = float(rng.uniform(0, 90)), float(rng.uniform(0, 360))
        got = shadow_classes(m, grid, h, pts, zen, az)
        np.testing.assert_array_equal(got, _shadow_classes_from_rays(m, grid, h, pts, zen, az))
        # factored: the points on a grid of a few heights (shared east / north / up values)
        # and the random ones, repeated
        gx, gy = np.meshgrid(np.arange(-40, 40) * 37.5, np.arange(-30, 30) * 37.5)
        grid_pts = np.stack([gx.ravel(), gy.ravel(),
                             rng.choice([0.0, 3.0, 0.05 * h], gx.size)], axis=1)
        both = np.concatenate([grid_pts, pts, pts[:50]])
        np.testing.assert_array_equal(
            shadow_classes(m, grid, h, FactoredPoints.of(both), zen, az),
            _shadow_classes_from_rays(m, grid, h, both, zen, az))
        flat = shadow_classes(m, grid, h, pts[:, :2], zen, az)
        ground = np.concatenate([pts[:, :2], np.zeros((800, 1))], axis=1)
        np.testing.assert_array_equal(flat, _shadow_classes_from_rays(m, grid, h, ground, zen,
                                                                      az))
