"""Reading and writing the learned model's files (skycast.storage.models)."""

import json
import os

import pytest

from skycast.errors import ConfigError
from skycast.storage.models import (
    load_learned_model,
    read_model,
    shipped_model_path,
    write_model,
)


def test_shipped_model_files():
    f = read_model()
    assert f.source == str(shipped_model_path())
    assert f.text.startswith("tree")  # LightGBM's text format
    assert f.meta["training"]["source"].startswith("synthetic twin")
    assert load_learned_model() is load_learned_model()  # cached


def test_write_read_round_trip_and_errors(tmp_path):
    f = read_model()
    p = write_model(tmp_path / "sub" / "m.txt", f.text, f.meta)
    g = read_model(p)
    assert g.text == f.text and g.meta == f.meta
    assert load_learned_model(p).meta["features"] == f.meta["features"]
    with pytest.raises(ConfigError, match="not found"):
        read_model(tmp_path / "none.txt")
    p.with_suffix(".json").write_text("{not json")
    with pytest.raises(ConfigError, match="not JSON"):
        read_model(p)
    side = p.with_suffix(".json")
    side.write_text(json.dumps({**f.meta, "lightgbm_version": "2.3.0"}))
    os.utime(side, ns=(side.stat().st_atime_ns, side.stat().st_mtime_ns + 10**9))
    with pytest.raises(ConfigError, match="LightGBM"):
        load_learned_model(p)  # a rewritten sidecar is read again, not the cached model
