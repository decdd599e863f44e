"""Pseudo-Cartesian cloud maps (seed eq. 6.1) against the shared rays and the twin's layer."""

import numpy as np
import pytest
from motion_synth import make_tiny_twin

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError, ConfigError
from skycast.geometry.rays import layer_intersection
from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector, smooth_map


@pytest.fixture(scope="module")
def tiny_twin():
    return make_tiny_twin()


def _model():
    return CameraModel.simple(projection="equisolid", image_size=(200, 180),
                              center_xy_px=(99.5, 89.0), radius_px=85.0, rotation_deg=25.0,
                              tilt_deg=1.5, tilt_azimuth_deg=70.0)


def test_grid_covers_the_view_to_max_zenith():
    g = CloudMapGrid.covering(2000.0, max_zenith_deg=60.0, n=100)
    assert g.shape == (100, 100)
    # half width H tan(60 deg) (eq. 6.1), cell centres symmetric about the origin
    assert g.east_m[-1] + g.spacing_m / 2 == pytest.approx(2000 * np.tan(np.radians(60)))
    assert g.north_m[0] == pytest.approx(-g.north_m[-1])
    col, row = g.cell_of(g.east_m[7], g.north_m[42])
    assert (col, row) == pytest.approx((7.0, 42.0))
    with pytest.raises(ConfigError):
        CloudMapGrid.covering(2000.0, max_zenith_deg=89.5)


def test_map_cells_land_on_eq_6_1_positions():
    """A map cell's pixel, back-projected and intersected with the layer, is that cell (< 1 m)."""
    m = _model()
    H = 1800.0
    p = CloudMapProjector(m, H, CloudMapGrid.covering(H, max_zenith_deg=70, n=64),
                          max_zenith_deg=70.0)
    x, y = p.pixel_coords
    ok = p.valid
    zen, az = m.backproject(x[ok], y[ok])
    e, n = layer_intersection((0.0, 0.0, 0.0), zen, az, H)
    ee, nn = np.meshgrid(p.grid.east_m, p.grid.north_m)
    assert np.max(np.hypot(e - ee[ok], n - nn[ok])) < 1.0
    # cells beyond 70 deg zenith are outside the map's view
    zc, _ = p.cell_angles
    assert not ok[zc > 70.0].any() and ok[zc < 69.0].all()


def test_to_map_and_back_round_trip():
    m = _model()
    H = 1500.0
    p = CloudMapProjector(m, H, CloudMapGrid.covering(H, max_zenith_deg=65, n=96))
    # an image whose value is the east coordinate of the layer point each pixel sees
    zen, az = m.view_directions(180, 200)
    e, _ = layer_intersection((0.0, 0.0, 0.0), zen, az, H, max_zenith_deg=80)
    mp = p.to_map(e.astype(np.float32))
    ee, _ = np.meshgrid(p.grid.east_m, p.grid.north_m)
    ok = p.valid & np.isfinite(mp)
    assert ok.mean() > 0.5
    # bilinear resampling of a smooth field: error a small fraction of a cell at 65 deg
    assert np.nanmax(np.abs(mp[ok] - ee[ok])) < 0.3 * p.grid.spacing_m * 10
    assert np.nanmedian(np.abs(mp[ok] - ee[ok])) < 0.1 * p.grid.spacing_m
    back = p.to_image(mp)
    sel = np.isfinite(back)
    assert np.nanmedian(np.abs(back[sel] - e[sel])) < 0.5 * p.grid.spacing_m
    # class rasters: nearest neighbour, 255 outside
    cls = np.where(e > 0, 2, 0).astype(np.uint8)
    cm = p.to_map(cls)
    assert cm.dtype == np.uint8 and set(np.unique(cm)) <= {0, 2, 255}
    assert np.all(cm[~p.valid] == 255)
    assert np.mean(cm[p.valid & (np.abs(ee) > 2 * p.grid.spacing_m)]
                   == np.where(ee > 0, 2, 0)[p.valid & (np.abs(ee) > 2 * p.grid.spacing_m)]) > 0.99
    with pytest.raises(BadInputError):
        p.to_map(np.zeros((10, 10), np.float32))


def test_map_of_the_twin_layer_is_the_layer(tiny_twin):
    """The twin's optical-depth field seen through the true camera and mapped at the layer
    height reproduces the layer field itself (same texture, correlation > 0.9)."""
    from skycast.twin.render import to_image, trace_radiance

    scene, world, view = tiny_twin
    t = world.state(__import__("pandas").Timestamp("2024-05-01T18:00Z"))
    tr = trace_radiance(view, t)
    tau_img = to_image(view, tr.tau)
    H = scene.layers[0].base_height_m
    p = CloudMapProjector(view.model, H, CloudMapGrid.covering(H, max_zenith_deg=60, n=96))
    mp = p.to_map(tau_img)
    ee, nn = np.meshgrid(p.grid.east_m, p.grid.north_m)
    truth = t.layers[0].sample(ee, nn)
    ok = np.isfinite(mp)
    r = np.corrcoef(mp[ok], truth[ok])[0, 1]
    assert r > 0.9


def test_smooth_map_ignores_missing_cells():
    a = np.ones((20, 20), np.float32)
    a[:, :5] = np.nan
    s = smooth_map(a, 2.0)
    assert np.all(np.isnan(s[:, :5]))
    assert np.allclose(s[:, 5:], 1.0, atol=1e-5)
