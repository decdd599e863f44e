"""Versioned instrument references in the archive (as calibrations, with a validity start)."""

import numpy as np
import pandas as pd
import pytest

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.references import (
    list_references,
    load_reference,
    reference_name,
    store_reference,
)


def _flat(v, shape=(4, 5)):
    return {"flat": (("y", "x"), np.full(shape, v, np.float32), {"units": "1"})}


def test_versions_by_validity_start(tmp_path):
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    t1, t2 = pd.Timestamp("2024-01-01", tz="UTC"), pd.Timestamp("2024-03-01", tz="UTC")
    rid = store_reference(arc, "s", "cam", "flat", _flat(1.0), valid_from=t1,
                          metrics={"prnu_percent": 1.0, "x": float("nan")}, source="lab")
    assert rid == "s/cam/flat/2024-01-01T00:00:00Z"
    store_reference(arc, "s", "cam", "flat", _flat(2.0), valid_from=t2)
    assert reference_name("cam", "flat") in [f"references/{p}" for p in ["cam/flat"]]
    ds, e = load_reference(str(tmp_path / "a.zarr"), "s", "cam", "flat",
                           at=pd.Timestamp("2024-02-01", tz="UTC"))
    assert e["id"] == rid and float(ds["flat"].mean()) == 1.0 and e["metrics"]["x"] is None
    ds, e = load_reference(arc, "s", "cam", "flat")
    assert float(ds["flat"].mean()) == 2.0 and ds["flat"].attrs["units"] == "1"
    store_reference(arc, "s", "cam", "flat", _flat(3.0), valid_from=t1)  # replaces
    es = list_references(arc, "s", "cam", "flat")
    assert [e["valid_from"][:10] for e in es] == ["2024-01-01", "2024-03-01"]
    ds, _ = load_reference(arc, "s", "cam", "flat", at=t1)
    assert float(ds["flat"].mean()) == 3.0


def test_reference_errors(tmp_path):
    arc = Archive(str(tmp_path / "b.zarr"), "a")
    t = pd.Timestamp("2024-01-01", tz="UTC")
    with pytest.raises(BadInputError, match="no flat reference stored"):
        load_reference(arc, "s", "cam", "flat")
    store_reference(arc, "s", "cam", "flat", _flat(1.0), valid_from=t)
    with pytest.raises(BadInputError, match="valid at 2023"):
        load_reference(arc, "s", "cam", "flat", at=pd.Timestamp("2023-06-01", tz="UTC"))
    with pytest.raises(BadInputError, match="shape"):
        store_reference(arc, "s", "cam", "flat", _flat(1.0, (5, 5)),
                        valid_from=pd.Timestamp("2024-02-01", tz="UTC"))
    with pytest.raises(BadInputError, match="unknown reference kind"):
        store_reference(arc, "s", "cam", "gains", _flat(1.0), valid_from=t)
    with pytest.raises(BadInputError, match="timezone-aware"):
        store_reference(arc, "s", "cam", "flat", _flat(1.0), valid_from="2024-01-01")


def test_replacing_the_only_version(tmp_path):
    """Storing a reference again with the one stored version's validity start replaces it (a
    rerun of the demo's characterisation on its own archive did this, and failed)."""
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    t1 = pd.Timestamp("2014-05-12", tz="UTC")
    store_reference(arc, "s", "cam", "flat", _flat(1.0), valid_from=t1)
    rid = store_reference(arc, "s", "cam", "flat", _flat(4.0), valid_from=t1)
    es = list_references(arc, "s", "cam", "flat")
    assert [e["id"] for e in es] == [rid]
    ds, _ = load_reference(arc, "s", "cam", "flat")
    assert float(ds["flat"].mean()) == 4.0 and ds.sizes == {"y": 4, "x": 5}
