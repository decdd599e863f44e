"""Image ingestion end to end (undecorated task functions): real WAHRSIS brackets, a synthetic raw
bracket with known radiance, single frames, and skip-bad quarantine.

WAHRSIS images: Savoy et al., FSavoy/cloud-base-reconstruction (BSD-3-Clause).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.configs import load_config
from skycast.storage.images import discover, read_capture
from skycast.tasks.ingest import ingest_capture, plan_images, record_results

REDUCE = 8  # 648x432 and 750x500 px: keeps the test fast and small in memory


def _ingest(url, site, inst, src, *, skip_bad=False, **kw):
    """One image run as the command line does it: plan, every capture, commit."""
    plan = plan_images(url, site, inst, str(src), skip_bad=skip_bad, **kw)
    fork = plan.fork()
    res = [ingest_capture(url, site.id, inst.model_dump_json(), c, fork=fork,
                          reduce=kw.get("reduce", 1)) for c in plan.captures]
    record_results(plan, res, skip_bad=skip_bad)
    return plan, res


@pytest.fixture(scope="module")
def wahrsis_archive(shared_data, configs_dir, tmp_path_factory):
    url = str(tmp_path_factory.mktemp("w") / "w.zarr")
    site = load_config(configs_dir / "sites" / "wahrsis-ntu.yaml", "site")
    out = {}
    for name in ("wahrsis3", "wahrsis4"):
        inst = load_config(configs_dir / "instruments" / f"{name}.yaml", "instrument")
        src = shared_data / "wahrsis-stereo" / name
        plan, res = _ingest(url, site, inst, src, reduce=REDUCE)
        out[name] = (inst, src, plan, res)
    return url, site, out


@pytest.mark.parametrize("name", ["wahrsis3", "wahrsis4"])
def test_wahrsis_bracket_ingested_as_hdr(wahrsis_archive, name):
    url, site, out = wahrsis_archive
    inst, src, plan, res = out[name]
    assert [r["status"] for r in res] == ["written"]
    assert res[0]["method"] == "jpeg-debevec-malik"
    a = Archive(url, "r")
    ds = a.images(site.id, name)
    assert ds.sizes["time"] == 1
    assert pd.Timestamp(ds.time.values[0]) == pd.Timestamp("2015-10-29 04:58:01")  # 12:58:01 SGT
    h, w = inst.height // REDUCE, inst.width // REDUCE
    assert ds.image.shape == (1, h, w, 3)
    prov = json.loads(str(ds.provenance.values[0]))
    assert len(prov["source_files"]) == 3 and prov["reduce"] == REDUCE
    rad = ds.image.values[0].astype(np.float64) * float(ds.scale_factor.values[0])
    assert np.isfinite(rad).all() and (ds.image.values != 65535).all()  # no missing codes
    frames = read_capture(discover(src, inst, site).captures[0], inst, reduce=REDUCE)
    # merged radiance increases with each exposure's pixel value where it is unsaturated:
    # medians of radiance in bins of 8 pixel values (8..247) increase strictly, by >= 5 %.
    for f in frames:
        for c in range(3):
            p, L = f[..., c].ravel(), rad[..., c].ravel()
            med = [np.median(L[(p >= b) & (p < b + 8)]) for b in range(8, 248, 8)
                   if ((p >= b) & (p < b + 8)).sum() > 20]
            assert len(med) >= 20
            assert (np.diff(med) / np.asarray(med[:-1]) > 0.05).all()
    prev = a.previews(site.id, name).preview.values[0]
    assert prev.dtype == np.uint8 and max(prev.shape[:2]) == 512 and 20 < prev.mean() < 235


def test_wahrsis4_sun_finite_and_brightest(wahrsis_archive):
    url, site, out = wahrsis_archive
    inst, src, _, _ = out["wahrsis4"]
    ds = Archive(url, "r").images(site.id, "wahrsis4")
    rad = ds.image.values[0].astype(np.float64) * float(ds.scale_factor.values[0])
    lum = rad.mean(axis=2)
    low = read_capture(discover(src, inst, site).captures[0], inst, reduce=REDUCE)[0]
    sun = low.min(axis=2) >= 250  # saturated even in the shortest exposure: the sun disc
    assert 5 <= sun.sum() <= 0.001 * sun.size
    iy, ix = np.unravel_index(np.argmax(lum), lum.shape)
    assert sun[max(iy - 3, 0):iy + 4, max(ix - 3, 0):ix + 4].any()  # brightest pixel at the sun
    assert np.isfinite(lum[sun]).all()
    assert np.median(lum[sun]) > np.percentile(lum, 99.9)


def test_rerun_is_idempotent(wahrsis_archive):
    url, site, out = wahrsis_archive
    inst, src, plan, _ = out["wahrsis3"]
    before = Archive(url, "r").images(site.id, "wahrsis3").image.values.copy()
    snap = Archive(url, "r").snapshot_id
    r = ingest_capture(url, site.id, inst.model_dump_json(), plan.captures[0], reduce=REDUCE)
    assert r["status"] == "done"
    plan2, res2 = _ingest(url, site, inst, src, reduce=REDUCE)
    assert [c["slot"] for c in plan2.captures] == [0] and res2[0]["status"] == "done"
    assert Archive(url, "r").snapshot_id == snap  # nothing to commit: no new snapshot
    a = Archive(url, "r")
    assert a.images(site.id, "wahrsis3").sizes["time"] == 1
    np.testing.assert_array_equal(a.images(site.id, "wahrsis3").image.values, before)


SITE = SiteConfig(id="syn", latitude=32.9, longitude=-117.2, altitude_m=100)


def test_raw_bracket_recovers_known_radiance(tmp_path):
    """A smooth known radiance rendered into three 12-bit RGGB exposures (ratio 4) is recovered."""
    h, w = 48, 64
    inst = InstrumentConfig(
        id="usi1", site="syn", kind="usi", bayer_pattern="RGGB", bit_depth=12, image_size=(w, h),
        exposure_times_s=(0.0025, 0.01, 0.04), exposure_regex=r"_(?P<exp>e\d)\.npy$",
        exposure_labels=("e0", "e1", "e2"), filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
        filename_time_format="%Y%m%d_%H%M%S")
    yy, xx = np.mgrid[0:h, 0:w]
    truth = np.stack([200 + 40 * xx, 300 + 30 * yy, 500 + 20 * (xx + yy)], axis=-1).astype(float)
    cfa = np.empty((h, w))  # RGGB mosaic of the truth [counts at the longest exposure]
    cfa[0::2, 0::2] = truth[0::2, 0::2, 0]
    cfa[0::2, 1::2] = truth[0::2, 1::2, 1]
    cfa[1::2, 0::2] = truth[1::2, 0::2, 1]
    cfa[1::2, 1::2] = truth[1::2, 1::2, 2]
    for k, t in enumerate(inst.exposure_times_s):
        frame = np.clip(np.round(cfa * t / inst.exposure_times_s[-1]), 0, 4095).astype(np.uint16)
        np.save(tmp_path / f"usi_20240601_120000_e{k}.npy", frame)
    url = str(tmp_path / "a.zarr")
    _, (r,) = _ingest(url, SITE, inst, tmp_path)
    assert r["status"] == "written" and r["method"] == "raw-hdr"
    ds = Archive(url, "r").images(SITE.id, "usi1")
    rad = ds.image.values[0] * float(ds.scale_factor.values[0])
    inner = (slice(2, -2), slice(2, -2))  # bilinear demosaicing is exact for linear fields
    rel = np.abs(rad[inner] - truth[inner]) / truth[inner]
    assert rel.max() < 0.01, rel.max()
    # --reduce 2: block average after demosaicing; a linear field's 2x2 mean is its centre value
    url2 = str(tmp_path / "b.zarr")
    assert _ingest(url2, SITE, inst, tmp_path, reduce=2)[1][0]["status"] == "written"
    ds = Archive(url2, "r").images(SITE.id, "usi1")
    rad2 = ds.image.values[0] * float(ds.scale_factor.values[0])
    truth2 = truth.reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3))
    rel2 = np.abs(rad2[1:-1, 1:-1] - truth2[1:-1, 1:-1]) / truth2[1:-1, 1:-1]
    assert rad2.shape == (h // 2, w // 2, 3) and rel2.max() < 0.01, rel2.max()


def _png(path, v, w=16, h=12):
    Image.fromarray(np.full((h, w, 3), v, np.uint8)).save(path)


def test_single_frames_and_skip_bad(tmp_path):
    inst = InstrumentConfig(id="g", site="syn", image_size=(16, 12),
                            filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
                            filename_time_format="%Y%m%d_%H%M%S")
    src = tmp_path / "imgs"
    src.mkdir()
    for i in range(4):
        _png(src / f"g_20240601_12000{i}.png", 10 * i)
    (src / "g_20240601_120004.png").write_bytes((src / "g_20240601_120001.png").read_bytes()[:-20])
    _png(src / "g_20240601_120005.png", 1, w=20)  # wrong size
    (src / "g_garbage.png").write_bytes(b"x")  # no timestamp
    url = str(tmp_path / "a.zarr")
    with pytest.raises(BadInputError, match="g_garbage.png: no timestamp"):
        plan_images(url, SITE, inst, str(src))
    # without --skip-bad one corrupt file drops the whole run: nothing is stored
    plan = plan_images(url, SITE, inst, str(src), skip_bad=True)
    assert len(plan.captures) == 6 and len(plan.rejected) == 1
    fork = plan.fork()
    res = [ingest_capture(url, SITE.id, inst.model_dump_json(), c, fork=fork)
           for c in plan.captures]
    with pytest.raises(BadInputError, match="g_20240601_120004.png: truncated or corrupt"):
        record_results(plan, res, skip_bad=False)
    assert Archive(url, "r").instruments(SITE.id) == []
    assert Archive(url, "r").quarantined(SITE.id) == []
    plan, res = _ingest(url, SITE, inst, src, skip_bad=True)
    assert {s: sum(r["status"] == s for r in res) for s in ("written", "bad")} == {
        "written": 4, "bad": 2}
    a = Archive(url, "r")
    q = {r["source"].rsplit("/", 1)[-1]: r["reason"] for r in a.quarantined(SITE.id)}
    assert set(q) == {"g_garbage.png", "g_20240601_120004.png", "g_20240601_120005.png"}
    assert "wrong image size 20x12" in q["g_20240601_120005.png"]
    ds = a.images(SITE.id, "g")
    assert ds.sizes["time"] == 4
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [0, 10, 20, 30])  # stored as is
    # the bad captures' slots were removed before the commit: no empty slot is stored
    assert a.image_times(SITE.id, "g").size == 4 and a.image_ledger(SITE.id, "g").count() == 4
    assert [r["kind"] for r in a.summary()] == ["images", "quarantine"]


def test_late_images_inserted_in_time_order(tmp_path):
    """Images older than the stored ones arrive later: appended as new slots, read in order."""
    inst = InstrumentConfig(id="g", site="syn", image_size=(16, 12),
                            filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
                            filename_time_format="%Y%m%d_%H%M%S")
    first, late = tmp_path / "a", tmp_path / "b"
    first.mkdir()
    late.mkdir()
    _png(first / "g_20240601_120000.png", 1)
    _png(first / "g_20240601_120200.png", 2)
    _png(late / "g_20240601_120100.png", 3)  # arrives after 12:02 was stored
    _png(late / "g_20240601_115900.png", 4)  # older than everything stored
    url = str(tmp_path / "a.zarr")
    _ingest(url, SITE, inst, first)
    before = Archive(url, "r").images(SITE.id, "g").image.values.copy()
    plan, res = _ingest(url, SITE, inst, late)
    assert sorted(c["slot"] for c in plan.captures) == [2, 3]
    assert [r["status"] for r in res] == ["written", "written"]
    ds = Archive(url, "r").images(SITE.id, "g")
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [4, 1, 3, 2])
    assert (np.diff(ds.time.values.astype("int64")) > 0).all()
    np.testing.assert_array_equal(ds.slot.values, [2, 0, 3, 1])  # new slots in time order
    np.testing.assert_array_equal(ds.image.values[[1, 3]], before)


def test_failed_run_leaves_the_cube_exactly_as_before(tmp_path):
    """One corrupt file among good ones (no --skip-bad): the stored cube is bit-identical after
    the failed run, and a good image inside the failed run's time range is then accepted."""
    from skycast.storage.integrity import stored_digests

    inst = InstrumentConfig(id="g", site="syn", image_size=(16, 12),
                            filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
                            filename_time_format="%Y%m%d_%H%M%S")
    stored, failing, later = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d in (stored, failing, later):
        d.mkdir()
    _png(stored / "g_20240601_130000.png", 1)
    _png(stored / "g_20240601_130100.png", 2)
    for k, m in enumerate(range(5, 11)):
        _png(failing / f"g_20240601_13{m:02d}00.png", 10 + k)
    (failing / "g_20240601_130800.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    _png(later / "g_20240601_130701.png", 99)
    url = str(tmp_path / "a.zarr")
    _ingest(url, SITE, inst, stored)
    before = stored_digests(Archive(url, "r"))
    with pytest.raises(BadInputError, match="g_20240601_130800.png"):
        _ingest(url, SITE, inst, failing)
    assert stored_digests(Archive(url, "r")) == before
    assert Archive(url, "r").image_times(SITE.id, "g").size == 2  # no empty slots
    _, (r,) = _ingest(url, SITE, inst, later)
    assert r["status"] == "written"
    ds = Archive(url, "r").images(SITE.id, "g")
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [1, 2, 99])
