"""Fault injection on every write path: the N-th store write fails, for every N.

A wrapping Zarr store (``FailingStore``) sits between the archive and its icechunk session and
raises ``OSError`` on the N-th write (``set``, ``set_if_not_exists``, ``delete``,
``delete_dir``): a stand-in for a full disk, a dropped connection or a killed process in the
middle of a write. N runs over every write of the operation and one more, the commit. After each
failure every stored key (metadata and chunks) must be bit-identical to what it was before
(``skycast.storage.integrity.stored_digests``), and running the operation again must complete
with the right result. The default suite runs a sample of N per path; the slow suite every N
and prints the table (writes failed, runs resumed, stored keys lost or changed).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from zarr.storage import WrapperStore

from skycast.camera.model import CameraModel
from skycast.config import InstrumentConfig, SiteConfig
from skycast.storage import calibrations
from skycast.storage.archive import Archive
from skycast.storage.integrity import changed_keys, stored_digests


class InjectedFault(OSError):
    """The failure the injector raises."""


class FailingStore(WrapperStore):
    """Counts writes through it and raises :class:`InjectedFault` on the ``fail_at``-th."""

    counter = {"n": 0, "fail_at": None}

    def _tick(self, what: str) -> None:
        c = self.counter
        c["n"] += 1
        if c["fail_at"] is not None and c["n"] == c["fail_at"]:
            raise InjectedFault(f"injected failure at write {c['n']} ({what})")

    async def set(self, key, value):
        self._tick(f"set {key}")
        return await self._store.set(key, value)

    async def set_if_not_exists(self, key, value):
        self._tick(f"set_if_not_exists {key}")
        return await self._store.set_if_not_exists(key, value)

    async def delete(self, key):
        self._tick(f"delete {key}")
        return await self._store.delete(key)

    async def delete_dir(self, prefix):
        self._tick(f"delete_dir {prefix}")
        return await self._store.delete_dir(prefix)


@pytest.fixture
def injector(monkeypatch):
    """Route every archive write through a FailingStore; ``inject(n)`` arms the n-th write
    (n = writes + 1 makes the commit fail)."""
    c = FailingStore.counter
    c.update(n=0, fail_at=None)
    monkeypatch.setattr(Archive, "_wrap_store", staticmethod(lambda s: FailingStore(s)))
    real_commit = Archive._commit_session

    def commit(session, message):
        c["n"] += 1
        if c["fail_at"] is not None and c["n"] == c["fail_at"]:
            raise InjectedFault(f"injected failure at the commit (write {c['n']})")
        return real_commit(session, message)

    monkeypatch.setattr(Archive, "_commit_session", staticmethod(commit))

    def inject(n):
        c.update(n=0, fail_at=n)

    return inject


SITE = SiteConfig(id="site", latitude=1.3, longitude=103.7, altitude_m=50)
T0 = pd.Timestamp("2024-06-01T04:00:00Z")


def _sensors(t, stations, vals, var="ghi"):
    ds = xr.Dataset({var: (("time", "station"), np.asarray(vals, float),
                           {"units": "W m-2", "long_name": var})},
                    coords={"time": pd.DatetimeIndex(t).tz_convert(None).to_numpy("datetime64[ns]"),
                            "station": np.asarray(stations, dtype=object),
                            "latitude": ("station", np.arange(len(stations), dtype=float))})
    ds.attrs["source_files"] = [f"{var}-{len(t)}.csv"]
    return ds


# -- the write paths: setup (what is stored before), op (the write), check (after the rerun) --

def _path_sensors(tmp_path):
    url = str(tmp_path / "s.zarr")
    t = pd.date_range(T0, periods=6, freq="10s")
    Archive(url, "w").write_sensors("site", "net", _sensors(t, ["a", "b"],
                                                            np.arange(12.).reshape(6, 2)))
    late = pd.date_range(T0 - pd.Timedelta("1min"), periods=9, freq="10s")  # overlaps
    new = _sensors(late, ["b", "c"], np.full((9, 2), 7.0))
    new.attrs["quarantine"] = [{"source": "x.csv", "reason": "a note"}]

    def op():
        Archive(url, "a").write_sensors("site", "net", new)

    def check():
        got = Archive(url, "r").sensors("site", "net").load()
        assert got.sizes == {"time": 12, "station": 3}
        assert got.ghi.sel(station="a").values[6:].tolist() == [0, 2, 4, 6, 8, 10]
        assert (got.ghi.sel(station="b").values[:9] == 7).all()
        assert Archive(url, "r").quarantined("site")[0]["reason"] == "a note"

    return url, op, check


def _raw_bracket(folder, stamp, scale):
    h, w = 16, 20
    for k, t in enumerate((0.0025, 0.01, 0.04)):
        frame = np.full((h, w), min(4000, int(scale * 1000 * t / 0.04)) + 10, np.uint16)
        np.save(folder / f"usi_{stamp}_e{k}.npy", frame)


INST = InstrumentConfig(
    id="usi1", site="site", kind="usi", bayer_pattern="RGGB", bit_depth=12, image_size=(20, 16),
    exposure_times_s=(0.0025, 0.01, 0.04), exposure_regex=r"_(?P<exp>e\d)\.npy$",
    exposure_labels=("e0", "e1", "e2"), filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
    filename_time_format="%Y%m%d_%H%M%S")
SITE_UTC = SiteConfig(id="site", latitude=1.3, longitude=103.7, altitude_m=50,
                      camera_timezone="UTC")


def _image_run(url, src, *, skip_bad=False):
    from skycast.tasks.ingest import ingest_capture, plan_images, record_results

    plan = plan_images(url, SITE_UTC, INST, str(src), skip_bad=skip_bad)
    fork = plan.fork()
    res = [ingest_capture(url, "site", INST.model_dump_json(), c, fork=fork)
           for c in plan.captures]
    return record_results(plan, res, skip_bad=skip_bad)


def _path_images(tmp_path):
    url = str(tmp_path / "i.zarr")
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    _raw_bracket(a, "20240601_120000", 1.0)
    _raw_bracket(a, "20240601_120200", 2.0)
    _raw_bracket(b, "20240601_120100", 3.0)  # late
    _raw_bracket(b, "20240601_120300", 4.0)
    _image_run(url, a)

    def op():
        _image_run(url, b)

    def check():
        ds = Archive(url, "r").images("site", "usi1")
        assert ds.sizes["time"] == 4 and (np.diff(ds.time.values.astype("int64")) > 0).all()
        assert Archive(url, "r").image_times("site", "usi1").size == 4

    return url, op, check


def _path_product_region(tmp_path):
    url = str(tmp_path / "p.zarr")
    n = 6
    tmpl = xr.Dataset({"cf": (("time",), np.full(n, np.nan), {"units": "1"})},
                      coords={"time": pd.date_range("2024-06-01", periods=n, freq="min")})
    arc = Archive(url, "w")
    arc.write_product_template("site", "cf", tmpl.chunk({"time": 2}))
    arc.write_product("site", "cf", tmpl.isel(time=slice(0, 2)).assign(cf=("time", [1., 2.])),
                      region={"time": slice(0, 2)})
    part = tmpl.isel(time=slice(2, 6)).assign(cf=("time", [3., 4., 5., 6.]))

    def op():
        Archive(url, "a").write_product("site", "cf", part, region={"time": slice(2, 6)})

    def check():
        a = Archive(url, "r")
        assert a.product("site", "cf").cf.values.tolist() == [1, 2, 3, 4, 5, 6]
        assert a.product_ledger("site", "cf").done_mask().all()

    return url, op, check


def _path_product_whole(tmp_path):
    url = str(tmp_path / "w.zarr")
    ds = xr.Dataset({"v": (("time", "y"), np.ones((3, 4)), {"units": "1"})},
                    coords={"time": pd.date_range("2024-06-01", periods=3, freq="min")},
                    attrs={"method": {"name": "rbr", "thin": 0.05}})
    Archive(url, "w").write_product("site", "cloud", ds, provenance={"run": 1})
    new = ds.assign(v=ds.v * 2, w=ds.v * 3)

    def op():
        Archive(url, "a").write_product("site", "cloud", new, provenance={"run": 2})

    def check():
        got = Archive(url, "r").product("site", "cloud").load()
        assert float(got.v.max()) == 2 and float(got.w.max()) == 3
        assert json.loads(got.attrs["provenance"]) == {"run": 2}

    return url, op, check


def _model(f):
    return CameraModel(projection="equidistant", image_size=(20, 16), alpha_x_px=f,
                       alpha_y_px=f, skew=0.0, x0_px=10.0, y0_px=8.0)


def _path_calibration(tmp_path):
    url = str(tmp_path / "c.zarr")
    calibrations.store_calibration(url, "site", "usi1", _model(100.0),
                                   valid_from=pd.Timestamp("2024-06-01", tz="UTC"),
                                   metrics={"rmse_px": 1.0, "n_points": 10})

    def op():
        calibrations.store_calibration(url, "site", "usi1", _model(101.0),
                                       valid_from=pd.Timestamp("2024-07-01", tz="UTC"),
                                       metrics={"rmse_px": 0.5, "n_points": 12})

    def check():
        entries = calibrations.list_calibrations(url, "site", "usi1")
        assert [e["model"]["alpha_x_px"] for e in entries] == [100.0, 101.0]

    return url, op, check


def _path_quarantine(tmp_path):
    url = str(tmp_path / "q.zarr")
    Archive(url, "w").quarantine("site", "a.jpg", "truncated")

    def op():
        Archive(url, "a").quarantine("site", "b.jpg", "wrong size")

    def check():
        recs = Archive(url, "r").quarantined("site")
        assert [r["source"] for r in recs] == ["a.jpg", "b.jpg"]

    return url, op, check


def _path_migration(tmp_path):
    import hashlib
    import importlib.util
    from pathlib import Path

    from skycast.storage.migrate import migrate_v1

    spec = importlib.util.spec_from_file_location(
        "skycast_v1_fixture", Path(__file__).parent / "test_migrate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    src = tmp_path / "v1.zarr"
    built = mod.build_v1(src)

    def op():
        migrate_v1(str(src))

    def check():
        mod.check_migrated(str(src), built)

    def fingerprint():  # the layout-1 archive at its path, file by file
        return {str(p.relative_to(src)): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(src.rglob("*")) if p.is_file()}

    return str(src), op, check, fingerprint


PATHS = {
    "sensor merge into a stored network": _path_sensors,
    "image ingest adding brackets to stored ones": _path_images,
    "product region write": _path_product_region,
    "product whole write": _path_product_whole,
    "calibration write": _path_calibration,
    "quarantine record": _path_quarantine,
    "migration from layout 1": _path_migration,
}


def _count_writes(make, tmp_path, inject) -> int:
    """Writes of one clean run of the operation, the commit included."""
    d = tmp_path / "count"
    d.mkdir()
    url, op, check, *_ = make(d)
    inject(None)
    op()
    check()
    return FailingStore.counter["n"]


def _sweep(make, tmp_path, inject, ns=None) -> dict:
    total = _count_writes(make, tmp_path, inject)
    # negative n count from the end: -1 is the commit, -2 a middle write
    ns = range(1, total + 1) if ns is None else sorted(
        {n if n > 0 else (total if n == -1 else max(1, total // 2)) for n in ns})
    out = {"writes": total, "failed": 0, "resumed": 0, "keys_lost_or_changed": 0}
    for n in ns:
        d = tmp_path / f"n{n}"
        d.mkdir()
        url, op, check, *fp = make(d)
        fingerprint = fp[0] if fp else (lambda url=url: stored_digests(Archive(url, "r")))
        before = fingerprint()
        inject(n)
        with pytest.raises(InjectedFault):
            op()
        out["failed"] += 1
        inject(None)
        diff = changed_keys(before, fingerprint())
        out["keys_lost_or_changed"] += len(diff["removed"]) + len(diff["changed"])
        assert diff == {"removed": [], "changed": [], "added": []}, (n, diff)
        op()  # the rerun completes
        check()
        out["resumed"] += 1
    return out


@pytest.mark.parametrize("name", list(PATHS))
def test_fault_sample(name, tmp_path, injector):
    """First write, a middle one and the commit of each path (the full sweep is slow)."""
    res = _sweep(PATHS[name], tmp_path, injector, ns=[1, -2, -1])
    assert res["failed"] == res["resumed"] >= 2 and res["keys_lost_or_changed"] == 0


@pytest.mark.slow
@pytest.mark.timeout(3000)
@pytest.mark.parametrize("name", list(PATHS))
def test_fault_sweep_every_write(name, tmp_path, injector, capsys):
    r = _sweep(PATHS[name], tmp_path, injector)
    with capsys.disabled():
        print(f"\n| {name} | {r['writes']} | {r['failed']} | {r['resumed']} | "
              f"{r['keys_lost_or_changed']} |  (fault injection: write path, writes incl. the "
              "commit, writes failed, runs resumed, stored keys lost or changed)")
    assert r["failed"] == r["resumed"] == r["writes"] and r["keys_lost_or_changed"] == 0
