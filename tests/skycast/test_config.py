import pytest

from skycast.config import (
    InstrumentConfig,
    SensorNetworkConfig,
    SiteConfig,
    config_hash,
    parse_config,
    resolve_timezone,
)
from skycast.errors import ConfigError


def test_minimal_site_accepted():
    s = parse_config("id: x\nlatitude: 37.4\nlongitude: -122.2\naltitude: 30\n", SiteConfig)
    assert s.camera_timezone == "UTC"


def test_legacy_spellings_read_as_the_convention():
    """docs/CONVENTIONS.md: unit suffixes and (x, y) pixel pairs; configs and archives written
    before the rule (``altitude``, ``circle_center_px`` as (row, col), ``center_px``) still read."""
    from skycast.twin.scene import TwinCamera

    old = parse_config("id: x\nlatitude: 37.4\nlongitude: -122.2\naltitude: 30\n", SiteConfig)
    new = parse_config("id: x\nlatitude: 37.4\nlongitude: -122.2\naltitude_m: 30\n", SiteConfig)
    assert old == new and new.altitude_m == 30.0 and "altitude_m" in new.model_dump()
    base = {"id": "c", "site": "x", "image_size": (640, 480), "circle_radius_px": 200.0}
    legacy = InstrumentConfig(**base, circle_center_px=(230.0, 320.5))  # (row, col)
    assert legacy.circle_center_xy_px == (320.5, 230.0)
    assert legacy == InstrumentConfig(**base, circle_center_xy_px=(320.5, 230.0))
    assert InstrumentConfig.model_validate_json(legacy.model_dump_json()) == legacy
    with pytest.raises(ValueError, match="not also the legacy"):
        InstrumentConfig(**base, circle_center_px=(1, 2), circle_center_xy_px=(2, 1))
    assert TwinCamera(id="u", center_px=(10.0, 12.0)).center_xy_px == (10.0, 12.0)


@pytest.mark.parametrize("bad", ["..", "a..b", "x..", "../etc", "a/b"])
def test_twin_scene_ids_are_safe_names(bad):
    """Scene, camera, layer and station ids become archive group names: the site rule."""
    from skycast.twin.scene import TwinCamera

    with pytest.raises(ValueError, match="not a safe name"):
        TwinCamera(id=bad)


def test_unknown_key_named():
    with pytest.raises(ConfigError, match=r"unknown key 'lattitude'"):
        parse_config("id: x\nlatitude: 1\nlongitude: 2\naltitude: 3\nlattitude: 4\n", SiteConfig, source="s.yaml")


def test_bad_value_names_field_and_source():
    with pytest.raises(ConfigError, match=r"bad.yaml.*latitude"):
        parse_config({"id": "x", "latitude": 123, "longitude": 0, "altitude_m": 0}, SiteConfig, source="bad.yaml")


def test_timezones():
    assert resolve_timezone("UTC+08:00").utcoffset(None).total_seconds() == 8 * 3600
    assert resolve_timezone("Asia/Singapore") is not None
    with pytest.raises(ConfigError, match="camera_timezone"):
        parse_config({"id": "x", "latitude": 0, "longitude": 0, "altitude_m": 0, "camera_timezone": "Mars/Olympus"}, SiteConfig)


def test_usi_needs_bayer():
    with pytest.raises(ConfigError, match="bayer_pattern"):
        parse_config({"id": "u", "site": "s", "kind": "usi", "image_size": [64, 64], "bit_depth": 12}, InstrumentConfig)


def test_exposures_sorted():
    with pytest.raises(ConfigError, match="shortest first"):
        parse_config({"id": "u", "site": "s", "image_size": [64, 64], "exposure_times_s": [0.1, 0.01]}, InstrumentConfig)


def test_duplicate_stations():
    st = {"id": "a", "variable": "ghi", "units": "W m-2"}
    with pytest.raises(ConfigError, match="duplicate station ids"):
        parse_config({"id": "n", "site": "s", "stations": [st, st]}, SensorNetworkConfig)


def test_shipped_configs_validate(configs_dir):
    from skycast.storage.configs import load_config

    for kind, sub in [("site", "sites"), ("instrument", "instruments"), ("sensors", "sensors"), ("domain", "domains")]:
        for f in sorted((configs_dir / sub).glob("*.yaml")):
            cfg = load_config(f, kind)
            assert len(config_hash(cfg)) == 16
