"""Readers and writers of the siting study."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from skycast.config import parse_config
from skycast.errors import BadInputError
from skycast.siting.config import SitingConfig
from skycast.storage.siting_io import load_siting_config, read_sensors


def _cfg(source: dict) -> SitingConfig:
    return parse_config({"id": "t", "source": source, "ramps": {"dt_s": 1},
                         "sites": [{"id": "a", "stations": ["s1"]},
                                   {"id": "b", "stations": ["s2"]}]}, SitingConfig)


def test_hope_melpitz_reader(shared_data):
    path = shared_data / "irradiance/hope-melpitz/hope_melpitz_1s.h5"
    x = read_sensors(_cfg({"kind": "sensor_file", "path": str(path), "format": "hope-melpitz"}))
    assert x.dims == ("time", "station") and x.shape == (3601, 50)
    assert x["time"].values[0] == np.datetime64("2013-09-08T09:15:00")
    assert x.attrs["units"] == "W m-2" and x["time"].attrs["timezone"] == "UTC"
    assert 30 < float(x.min()) and float(x.max()) < 1200
    assert "utm_easting_m" in x.coords and np.isfinite(x["utm_easting_m"]).all()


def test_missing_file_and_bad_windows_are_named(tmp_path, shared_data):
    with pytest.raises(BadInputError, match="nope.h5"):
        read_sensors(_cfg({"kind": "sensor_file", "path": str(tmp_path / "nope.h5"),
                           "format": "hope-melpitz"}))
    path = shared_data / "irradiance/pv-plant/sample_plant_1.h5"
    with pytest.raises(BadInputError, match="windows"):
        read_sensors(_cfg({"kind": "sensor_file", "path": str(path), "format": "pv-plant",
                           "windows": ["data_a", "data_z"]}))


def test_archive_sensor_table(tmp_path):
    from skycast.storage.archive import Archive

    t = pd.date_range("2013-09-08 09:15", periods=100, freq="1s").values.astype("datetime64[ns]")
    vals = np.random.default_rng(0).uniform(100, 900, (100, 2))
    ds = xr.Dataset({"ghi": (("time", "station"), vals, {"units": "W m-2"})},
                    coords={"time": t, "station": ["s1", "s2"]})
    uri = str(tmp_path / "arch.zarr")
    Archive(uri, "a").write_sensors("melpitz", "pyranometers", ds)
    cfg = _cfg({"kind": "archive", "uri": uri, "site": "melpitz", "network": "pyranometers",
                "start": "2013-09-08T09:15:10Z", "end": "2013-09-08T09:15:59Z"})
    x = read_sensors(cfg)
    assert x.shape == (50, 2)
    np.testing.assert_allclose(x.values, vals[10:60])
    with pytest.raises(BadInputError, match="no variable"):
        read_sensors(_cfg({"kind": "archive", "uri": uri, "site": "melpitz",
                           "network": "pyranometers", "variable_name": "dni"}))
    with pytest.raises(BadInputError, match="no such sensor table"):
        read_sensors(_cfg({"kind": "archive", "uri": uri, "site": "melpitz",
                           "network": "other"}))
    with pytest.raises(BadInputError, match="cannot open"):
        read_sensors(_cfg({"kind": "archive", "uri": str(tmp_path / "none.zarr"),
                           "site": "melpitz", "network": "pyranometers"}))


def test_pv_plant_window_selection(shared_data):
    path = shared_data / "irradiance/pv-plant/sample_plant_1.h5"
    x = read_sensors(_cfg({"kind": "sensor_file", "path": str(path), "format": "pv-plant",
                           "windows": ["a", "data_c"]}))
    assert x.shape == (2 * 361, 221) and x.name == "current"


def test_relative_paths_resolve_from_the_config_folder(tmp_path, shared_data):
    src = shared_data / "irradiance/hope-melpitz/hope_melpitz_1s.h5"
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "h.h5").symlink_to(src)
    (tmp_path / "c").mkdir()
    f = tmp_path / "c" / "s.yaml"
    f.write_text("id: t\nsource: {kind: sensor_file, path: ../d/h.h5, format: hope-melpitz}\n"
                 "sites: [{id: a, stations: ['2']}, {id: b, stations: ['7']}]\nramps: {dt_s: 1}\n")
    cfg = load_siting_config(f)
    assert cfg.source.path == str((tmp_path / "d" / "h.h5").resolve())


def test_shipped_study_paths_rebase_onto_the_data_folder(tmp_path, monkeypatch):
    """A shipped study names its file as ``.../shared/data/<rest>`` relative to the package's
    config folder, where an installed package has no data: ``data_dir`` (``skycast siting
    --data``), else $SKYCAST_SHARED_DATA, is the folder ``<rest>`` is read under."""
    data = tmp_path / "mydata"
    (data / "irradiance").mkdir(parents=True)
    (data / "irradiance" / "x.h5").write_bytes(b"")
    f = tmp_path / "pkg" / "configs" / "siting" / "s.yaml"
    f.parent.mkdir(parents=True)
    f.write_text("id: t\nsource: {kind: sensor_file, path: ../../../shared/data/irradiance/x.h5,"
                 " format: hope-melpitz}\nsites: [{id: a, stations: ['2']}, {id: b, stations: "
                 "['7']}]\nramps: {dt_s: 1}\n")
    monkeypatch.delenv("SKYCAST_SHARED_DATA", raising=False)
    monkeypatch.chdir(tmp_path / "pkg")  # no ../shared/data from here
    cfg = load_siting_config(f, data_dir=data)
    assert cfg.source.path == str((data / "irradiance" / "x.h5").resolve())
    monkeypatch.setenv("SKYCAST_SHARED_DATA", str(data))
    assert load_siting_config(f).source.path == cfg.source.path
    with pytest.raises(BadInputError, match=r"irradiance/x.h5 under the real data folder; give "
                                            r"that folder with --data DIR"):
        load_siting_config(f, data_dir=tmp_path / "pkg")
