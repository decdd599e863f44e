"""Scene validation and the k^-5/3 cloud fields (Cahalan and Snider 1989)."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.errors import ConfigError
from skycast.twin.clouds import LayerField, cloud_transmissivity, synthesize_field
from skycast.twin.scene import CloudLayer, instrument_config, parse_scene

from .conftest import LAYER, SITE, make_scene


@pytest.mark.parametrize("name", ["demo.yaml", "full.yaml"])
def test_shipped_scenes_validate(configs_dir, name):
    sc = parse_scene((configs_dir / "twin" / name).read_text(), source=name)
    kinds = sorted(c.kind for c in sc.cameras)
    assert kinds == ["tsi", "usi", "usi"]
    usi = [c for c in sc.cameras if c.kind == "usi"]
    baseline = np.hypot(*(np.subtract(usi[0].position_enu_m, usi[1].position_enu_m)[:2]))
    assert 800 < baseline < 1200  # "two HDR cameras about 1 km apart"
    assert len(sc.stations) == 6 and len(sc.plants) == 1


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match="unknown key 'cameras.0.focal'"):
        parse_scene({"id": "x", "site": SITE, "cameras": [{"id": "a", "focal": 3}]},
                    source="bad.yaml")


def test_duplicate_ids_rejected():
    with pytest.raises(ConfigError, match="duplicate cameras ids"):
        parse_scene({"id": "x", "site": SITE, "cameras": [{"id": "a"}, {"id": "a"}]})


def test_instrument_config_of_cameras():
    sc = make_scene(cameras=[{"id": "u", "base_exposure_s": 0.003},
                             {"id": "t", "kind": "tsi", "image_size": [640, 480]}])
    u, t = (instrument_config(sc, c) for c in sc.cameras)
    assert u.kind == "usi" and u.bit_depth == 12 and u.bayer_pattern == "RGGB"
    assert u.exposure_times_s == pytest.approx((0.003, 0.012, 0.048))
    assert t.kind == "tsi" and t.mirrored and t.image_size == (640, 480)


def _radial_spectrum(f, d):
    n = f.shape[0]
    p = np.abs(np.fft.fft2(f)) ** 2
    k = np.hypot(*np.meshgrid(np.fft.fftfreq(n, d), np.fft.fftfreq(n, d)))
    kb = np.fft.fftfreq(n, d)[1] * np.arange(1, n // 2)
    idx = np.digitize(k.ravel(), kb)
    e = np.bincount(idx, weights=p.ravel(), minlength=len(kb) + 1)[1:len(kb)]
    return kb[:-1] + 0.5 * (kb[1] - kb[0]), e


def test_field_has_minus_five_thirds_spectrum():
    d = 25.0
    f = synthesize_field(512, d, 1e6, seed=1)
    assert abs(f.mean()) < 1e-6 and f.std() == pytest.approx(1.0, rel=1e-5)
    k, e = _radial_spectrum(f, d)
    sel = (k > 8 / (512 * d)) & (k < 0.25 / d)
    slope = np.polyfit(np.log(k[sel]), np.log(e[sel]), 1)[0]
    assert slope == pytest.approx(-5 / 3, abs=0.15)


@pytest.mark.parametrize("cover", [0.2, 0.5, 0.8])
def test_cover_fraction_is_kept_over_time(cover):
    lay = CloudLayer(**{**LAYER, "cover_fraction": cover, "texture_scale_m": 800.0})
    fld = LayerField(lay)
    for t in (0.0, 900.0, 4000.0):
        assert fld.snapshot(t).cover_fraction == pytest.approx(cover, abs=0.06)


def test_frozen_advection_at_layer_velocity():
    lay = CloudLayer(**{**LAYER, "evolution_timescale_s": 1e12})
    fld = LayerField(lay)
    rng = np.random.default_rng(0)
    e, n = rng.uniform(-3000, 3000, (2, 500))
    dt = 120.0
    u, v = lay.velocity_ms
    a = fld.snapshot(1000.0).sample(e, n)
    b = fld.snapshot(1000.0 + dt).sample(e + u * dt, n + v * dt)
    np.testing.assert_allclose(a, b, atol=1e-3)
    assert (a > 0).mean() > 0.2  # not trivially empty


def test_shape_evolves_slowly():
    fld = LayerField(CloudLayer(**{**LAYER, "evolution_timescale_s": 1200.0}))
    g0, g1, g2 = (fld.gaussian(t).ravel() for t in (0.0, 60.0, 1200.0))
    assert np.corrcoef(g0, g1)[0, 1] > 0.98
    assert abs(np.corrcoef(g0, g2)[0, 1]) < 0.1


def test_thick_cloud_transmissivity_matches_seed_cloudy_peak():
    # seed 6.3.1 / fig. 6.9: modal cloudy clear-sky index about 0.4-0.45
    assert 0.38 < float(cloud_transmissivity(14.0)) < 0.45
    assert float(cloud_transmissivity(0.0)) == 1.0


def test_daylight_times_follow_window_cadence_and_sun():
    import pandas as pd

    from skycast.twin.world import TwinWorld, daylight_times

    sc = make_scene([], cadence_s=30, start_hour_utc=12.0, hours=15.0,
                    min_sun_elevation_deg=10.0)
    t = daylight_times(sc, "2024-05-01")
    assert (np.diff(t) == pd.Timedelta(seconds=30)).all() and str(t.tz) == "UTC"
    sol = TwinWorld(sc).solar_and_clearsky(t)
    assert (90 - sol["sun_zenith_deg"]).min() >= 10.0
    # the window around noon at the test site (UTC-7 solar) is kept, the night is not
    assert t[0] > pd.Timestamp("2024-05-01T13:00Z") and t[-1] < pd.Timestamp("2024-05-02T03:00Z")
    assert 1000 < len(t) < 1600


# --- short-lived fragments: cumulus life cycles (CloudLayer.fragments) -----------------------

FRAG = {**LAYER, "evolution_timescale_s": 1e12,
        "fragments": {"share": 0.5, "lifetime_s": 150.0, "outer_scale_m": 600.0}}


@pytest.mark.parametrize("cover", [0.2, 0.5, 0.8])
def test_fragments_keep_the_cover_fraction(cover):
    fld = LayerField(CloudLayer(**{**FRAG, "cover_fraction": cover}))
    for t in (0.0, 75.0, 150.0, 1234.5):
        assert fld.snapshot(t).cover_fraction == pytest.approx(cover, abs=0.06)
        assert float(fld.gaussian(t).std()) == pytest.approx(1.0, abs=0.08)


def test_fragments_decorrelate_over_their_lifetime_and_do_not_come_back():
    # the slow part frozen (1e12 s), half the variance in fragments living 150 s: the
    # correlation of g falls from 1 toward the slow share 0.5 over one lifetime and stays
    # there (a single rotating pair would be anti-correlated at 2 T and equal at 4 T)
    fld = LayerField(CloudLayer(**FRAG))
    g0 = fld.gaussian(300.0).ravel()

    def corr(dt):
        return float(np.corrcoef(g0, fld.gaussian(300.0 + dt).ravel())[0, 1])

    assert corr(15.0) > 0.97
    for dt in (150.0, 300.0, 450.0, 600.0, 1200.0):
        assert corr(dt) == pytest.approx(0.5, abs=0.1), dt


def test_fragments_move_with_their_layer():
    fld = LayerField(CloudLayer(**FRAG))
    rng = np.random.default_rng(1)
    e, n = rng.uniform(-3000, 3000, (2, 500))
    u, v = FRAG["velocity_ms"]
    a = fld.snapshot(1000.0).sample(e, n)
    b = fld.snapshot(1000.0 + 1.0).sample(e + u, n + v)  # one second: fragments barely change
    assert np.corrcoef(a, b)[0, 1] > 0.99


def test_fragments_unset_keep_existing_scene_hashes():
    from skycast.config import config_hash

    base = CloudLayer(**LAYER)
    # the hash of a layer without fragments is the hash of its fields without the new key
    import hashlib
    import json

    d = base.model_dump(mode="json")
    d.pop("fragments")
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    assert config_hash(base) == hashlib.sha256(blob.encode()).hexdigest()[:16]
    assert config_hash(CloudLayer(**FRAG)) != config_hash(CloudLayer(**{**FRAG, "fragments": None}))


# --- point snapshots: the same optical depth at a few points without the whole grid ----------

@pytest.mark.parametrize("layer", [
    LAYER, FRAG, {**LAYER, "optical_depth_spread": 0.5, "inner_scale_m": 60.0,
                  "small_scale_fraction": 0.3},
    {**LAYER, "cover_fraction": 0.0}, {**LAYER, "cover_fraction": 1.0}])
def test_point_snapshot_samples_equal_the_full_snapshot(layer):
    fld = LayerField(CloudLayer(**layer))
    rng = np.random.default_rng(4)
    # points far outside the periodic grid too (wrapped), and exactly on grid nodes
    e = np.concatenate([rng.uniform(-40000, 40000, 300), np.arange(-3, 4) * 25.0])
    n = np.concatenate([rng.uniform(-40000, 40000, 300), np.arange(-3, 4) * 25.0])
    for t in (0.0, 777.7, 5000.0):
        full, pts = fld.snapshot(t), fld.point_snapshot(t)
        a, b = full.sample(e, n), pts.sample(e, n)
        assert b.dtype == np.float32 and b.shape == e.shape
        # bilinear from the same node values: equal to float32 rounding
        np.testing.assert_allclose(b, a, rtol=2e-6, atol=1e-6)
        assert np.array_equal(b > 0, a > 0)
        assert pts.cover_fraction == full.cover_fraction
        fp = np.full(e.shape, 200.0)  # footprint sampling is the full snapshot's
        np.testing.assert_array_equal(pts.sample(e, n, footprint_m=fp),
                                      full.sample(e, n, footprint_m=fp))
    if 0 < layer["cover_fraction"] < 1:
        assert (a > 0).mean() > 0.05  # not trivially empty


@pytest.mark.parametrize("layer", [
    LAYER, FRAG, {**LAYER, "optical_depth_spread": 0.8}, {**LAYER, "cover_fraction": 0.0},
    {**LAYER, "cover_fraction": 1.0}, {**LAYER, "cover_fraction": 0.5},
    # a vanishing optical depth: the product underflows, so the grid's tau decides
    {**LAYER, "optical_depth": 1e-44}])
def test_cover_fraction_without_the_optical_depth_equals_the_grids(layer):
    fld = LayerField(CloudLayer(**layer))
    for t in (0.0, 31.0, 777.7, 5000.0, 86400.0):
        assert fld.cover_fraction_at(t) == float(np.mean(fld.snapshot(t).tau > 0))


def test_layer_tables_equal_the_stacked_per_time_tables():
    # the twin's layer truth (tasks/twin.py): one dataset for all times, point snapshots
    # (cover without the grid's optical depth) against the per-time tables of full snapshots
    import pandas as pd
    import xarray as xr

    from skycast.twin.truth import layer_table, layer_tables
    from skycast.twin.world import TwinWorld

    world = TwinWorld(make_scene([LAYER, {**FRAG, "id": "frag", "base_height_m": 3000.0}]))
    tt = pd.date_range("2014-05-13 18:00", periods=4, freq="7min", tz="UTC")
    sol = world.solar_and_clearsky(tt)
    ref = xr.concat([layer_table(world.state(t, solar=sol.loc[t])) for t in tt], dim="time")
    new = layer_tables([world.state(t, solar=sol.loc[t], points=True) for t in tt])
    xr.testing.assert_identical(new, ref)
    for k in ref.variables:
        assert new[k].dtype == ref[k].dtype and new[k].dims == ref[k].dims
    assert 0 < float(ref["cloud_fraction"].min()) < 1
