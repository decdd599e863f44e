"""Forecast domains in latitude/longitude (seed 6.2, 6.5.1, eq. 6.3): GeoJSON targets and a
GeoTIFF DEM (written here with rasterio), converted once to the site's ENU frame.

The DEM is a tilted plane in latitude/longitude, so bilinear sampling is exact and the
expected up of every cell is analytic: its ground height less the camera's, less the tangent
plane's curvature drop d^2 / (2 R) (0.03 m at 700 m). Tolerances: 1 cm.
"""

import json

import numpy as np
import pytest

from skycast.errors import BadInputError
from skycast.geometry.geodetic import meridian_radius_m, prime_vertical_radius_m

LAT0, LON0, H0 = 32.88, -117.23, 120.0  # the site: its reference camera
SLOPE_LAT, SLOPE_LON = 900.0, -400.0  # DEM [m per degree]: 0.8 % up to the north


class _Site:
    latitude, longitude, altitude_m = LAT0, LON0, H0


def _ground(lat, lon):
    return 100.0 + SLOPE_LAT * (lat - LAT0) + SLOPE_LON * (lon - LON0)


M = meridian_radius_m(LAT0) + H0
N = prime_vertical_radius_m(LAT0) + H0
COS = np.cos(np.radians(LAT0))


def _latlon(e, n):  # first order, enough for placing test geometry (errors < 1 mm at 1 km)
    return LAT0 + np.degrees(n / M), LON0 + np.degrees(e / (N * COS))


def _expected_up(e, n, h_ground):
    r = 1.0 / (np.cos(np.arctan2(n, e)) ** 2 / N + np.sin(np.arctan2(n, e)) ** 2 / M)
    return h_ground - H0 - (e * e + n * n) / (2 * r)


@pytest.fixture
def rio():
    return pytest.importorskip("rasterio", reason=(
        "RASTERIO NOT INSTALLED: GeoTIFF DEM domains untested (pip install 'skycast[geo]')"))


@pytest.fixture
def dem_file(rio, tmp_path):
    from skycast.storage.geo import write_dem_geotiff

    cell = 0.0005  # deg, ~55 m x 47 m
    west, north = LON0 - 0.02, LAT0 + 0.02
    cols, rows = np.arange(80), np.arange(80)
    lon_c = west + (cols + 0.5) * cell
    lat_c = north - (rows + 0.5) * cell
    z = _ground(lat_c[:, None], lon_c[None, :])
    return write_dem_geotiff(tmp_path / "dem.tif", z, west_deg=west, north_deg=north,
                             cell_deg=cell)


def _geojson(path):
    sq = [(-200, -200), (200, -200), (200, 200), (-200, 200), (-200, -200)]
    ring = [[float(_latlon(e, n)[1]), float(_latlon(e, n)[0])] for e, n in sq]
    lat_p, lon_p = _latlon(300.0, -150.0)
    lat_q, lon_q = _latlon(-250.0, 100.0)
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "block-a", "capacity_w": 2e6, "tilt_deg": 20},
         "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"id": "pyr-1", "height_above_ground_m": 1.5},
         "geometry": {"type": "Point", "coordinates": [lon_p, lat_p]}},
        {"type": "Feature", "properties": {"name": "mast"},
         "geometry": {"type": "Point", "coordinates": [lon_q, lat_q, 150.0]}}]}
    path.write_text(json.dumps(doc))
    return path


def test_dem_sampling_is_bilinear_and_nan_outside(dem_file):
    from skycast.storage.geo import open_dem

    dem = open_dem(dem_file)
    lat = LAT0 + np.array([0.0, 0.0123, -0.017])
    lon = LON0 + np.array([0.0, -0.0091, 0.0155])
    np.testing.assert_allclose(dem.elevation_at(lat, lon), _ground(lat, lon), atol=1e-3)
    assert np.isnan(dem.elevation_at(LAT0 + 0.05, LON0))


def test_domain_yaml_with_geojson_and_dem(dem_file, tmp_path):
    from skycast.forecast.targets import grid_from_domain, targets_from_domain
    from skycast.tasks.forecast_inputs import load_domain, resolve_geo_domain

    _geojson(tmp_path / "plant.geojson")
    (tmp_path / "plant.yaml").write_text(
        "id: geo-plant\nsite: s\nkind: targets\norigin_enu_m: [-700, -700]\nspacing_m: 50\n"
        "shape: [28, 28]\ntargets_geojson: plant.geojson\ndem: dem.tif\n")
    dom = load_domain(str(tmp_path / "plant.yaml"))
    enu, ground = resolve_geo_domain(dom, _Site())
    # every cell's ground height above the camera, analytic to 1 cm
    e = -700 + (np.arange(28) + 0.5) * 50
    ee, nn = np.meshgrid(e, e)
    expect = _expected_up(ee, nn, _ground(*_latlon(ee, nn)))
    assert ground.shape == (28, 28)
    np.testing.assert_allclose(ground, expect, atol=0.01)
    # the outline: a 400 m square around the camera, in metres east/north to 1 cm
    poly = enu.targets[0]
    assert poly.id == "block-a" and poly.capacity_w == 2e6 and poly.tilt_deg == 20
    np.testing.assert_allclose(poly.vertices_enu_m,
                               [(-200, -200), (200, -200), (200, 200), (-200, 200)], atol=0.01)
    p1, mast = enu.points
    assert p1.id == "pyr-1" and mast.id == "mast"
    np.testing.assert_allclose(p1.position_enu_m, (300, -150, _expected_up(
        300.0, -150.0, _ground(*_latlon(300.0, -150.0)) + 1.5)), atol=0.01)
    np.testing.assert_allclose(mast.position_enu_m[2], _expected_up(-250.0, 100.0, 150.0),
                               atol=0.01)
    # what the forecast traces: the polygon's 8 x 8 cells, each from its own DEM height
    grid = grid_from_domain(enu, altitude_m=ground)
    tg = targets_from_domain(enu, grid)
    assert tg.ids == ("block-a", "pyr-1", "mast")
    sel = tg.index == 0
    assert sel.sum() == 64
    rc = tg.grid_cells[sel]
    np.testing.assert_allclose(tg.points_enu_m[sel, 2], expect[rc[:, 0], rc[:, 1]], atol=0.01)
    assert np.ptp(tg.points_enu_m[sel, 2]) > 2.5  # the slope is resolved cell by cell


def test_dem_that_misses_the_grid_names_the_file(dem_file, tmp_path):
    from skycast.config import ForecastDomainConfig
    from skycast.tasks.forecast_inputs import resolve_geo_domain

    dom = ForecastDomainConfig(id="d", site="s", origin_enu_m=(-3000, -3000), spacing_m=100,
                               shape=(60, 60), dem=str(dem_file))
    with pytest.raises(BadInputError, match=r"dem.tif: does not cover \d+ of the forecast"):
        resolve_geo_domain(dom, _Site())


def test_bad_geojson_names_the_file(tmp_path):
    from skycast.storage.geo import read_geojson_features

    p = tmp_path / "bad.geojson"
    p.write_text(json.dumps({"type": "Feature", "geometry": {"type": "LineString",
                                                             "coordinates": [[0, 0], [1, 1]]}}))
    with pytest.raises(BadInputError, match=r"bad.geojson: feature 1: geometry 'LineString'"):
        read_geojson_features(p)
    with pytest.raises(BadInputError, match="no such GeoJSON file"):
        read_geojson_features(tmp_path / "missing.geojson")


def test_without_rasterio_the_error_names_the_extra(tmp_path, monkeypatch):
    import sys

    from skycast.storage.geo import open_dem

    (tmp_path / "dem.tif").write_bytes(b"II*\x00")
    monkeypatch.setitem(sys.modules, "rasterio", None)
    with pytest.raises(BadInputError, match=r"dem.tif: reading a GeoTIFF DEM needs rasterio: "
                                            r"pip install 'skycast\[geo\]'"):
        open_dem(tmp_path / "dem.tif")
