"""``bench/nightly.py --seed-calibration`` on a tiny twin (issue 21): the calibrations it stores
from the twin's true cameras are truth, so everything the nightly run computes through them is
written under a name holding ``truth`` and carries ``truth_assisted`` (in the product's
attributes and the stage's answer), exactly as a ``--camera truth`` run is named; what is
computed without them (the TSI, mapped with its nominal geometry) keeps the blind names. A blind
reader of the archive (``skycast.storage.truth.product_arrays``) then finds nothing computed from
truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from bench import truth_removal_tiny as tiny
from skycast.storage.archive import Archive

STAGES = ["calibrate", "detect", "motion", "height", "forecast", "verify", "report"]


@pytest.fixture(scope="module")
def seeded_run(tmp_path_factory):
    from bench.nightly import _seed_calibrations
    from skycast.flows.nightly import run_nightly_local
    from skycast.flows.twin import run_twin_generate_local

    root = tmp_path_factory.mktemp("seeded-nightly")
    f = tiny.write_files(root / "configs")
    scene = yaml.safe_load(Path(f["scene"]).read_text())
    scene["hours"] = 0.1  # 6 images a camera: enough for motion, a height and forecasts
    Path(f["scene"]).write_text(yaml.safe_dump(scene))
    url = str(root / "seeded.zarr")
    run_twin_generate_local(f["scene"], url, tiny.DAY, 1)
    seeded = _seed_calibrations(url, tiny.SITE, tiny.DAY)
    res = run_nightly_local(url, f["config"], tiny.DAY, tiny.DAY, stages=STAGES)
    return {"url": url, "seeded": seeded, "site_day": res["site_days"][0]}


def _groups(url: str) -> dict[str, dict]:
    """``{path below products/: attrs}`` of every product group holding arrays (ledgers and
    the twin's own truth groups aside)."""
    root = Archive(url, "r").root
    out: dict[str, dict] = {}

    def walk(g, prefix: str) -> None:
        if any(n != "ledger" for n, _ in g.arrays()):
            out[prefix.rstrip("/")] = dict(g.attrs)
        for name, sub in g.groups():
            if not (prefix == "" and name.startswith("truth")):
                walk(sub, f"{prefix}{name}/")

    walk(root[f"{tiny.SITE}/products"], "")
    return out


def test_products_through_a_seeded_calibration_are_named_truth(seeded_run):
    assert seeded_run["seeded"] == ["u1", "u2"]  # the HDR cameras; the TSI is never seeded
    st = seeded_run["site_day"]["stages"]
    assert all(st[s] == "done" for s in STAGES if s != "report"), st
    groups = _groups(seeded_run["url"])
    names = set(groups)
    for want in ("cloud_class/u1_truth", "cloud_class/u2_truth", "motion/u1_truth",
                 "height/tiny-pair_truth", "forecast/u1_truth", "forecast/u2_truth",
                 "forecast_verification/u1_truth", "cloud_class/t1", "motion/t1"):
        assert want in names, (want, sorted(names))
    for blind in ("cloud_class/u1", "cloud_class/u2", "motion/u1", "height/tiny-pair",
                  "forecast/u1", "forecast_verification/u1"):
        assert blind not in names, (blind, sorted(names))
    # the rule both ways: truth in the name exactly where the product says it is truth-assisted
    for name, attrs in groups.items():
        marked = "truth_assisted" in attrs
        assert marked == ("truth" in name), (name, attrs.get("truth_assisted"))
        if marked:
            assert "calibration" in json.loads(attrs["truth_assisted"]), (name, attrs)
            assert "TRUTH-ASSISTED" in attrs["truth_note"], (name, attrs)
    # a blind reader of the archive finds only what was computed without truth: the TSI's
    from skycast.storage.truth import product_arrays

    blind_paths = {p.rsplit("/", 1)[0] for p in product_arrays(
        Archive(seeded_run["url"], "r"), tiny.SITE)}
    assert blind_paths and all(p.endswith("/t1") for p in blind_paths), sorted(blind_paths)


def test_stage_answers_say_truth_assisted(seeded_run):
    from skycast.storage import nightly_state as state

    cps = state.checkpoints(Archive(seeded_run["url"], "r"), tiny.SITE, tiny.DAY)
    det = cps["detect"]["result"]
    for cam in ("u1", "u2"):
        assert det[cam]["truth_assisted"] == ["calibration"]
        assert det[cam]["product"] == f"cloud_class/{cam}_truth"
        assert cps["forecast"]["result"][cam]["truth_assisted"] == ["calibration"]
        assert "truth_assisted" in cps["calibrate"]["result"][cam]
    assert "truth_assisted" not in det["t1"] and det["t1"]["product"] == "cloud_class/t1"
    assert cps["height"]["result"]["tiny-pair"]["product"] == "height/tiny-pair_truth"
    assert cps["motion"]["result"]["u1"]["truth_assisted"] == ["calibration"]
    md = cps["report"]["result"]["markdown"]
    for stage in ("detect", "motion", "height", "forecast", "verify"):
        assert f"## {stage} (TRUTH-ASSISTED)" in md, stage


def test_worker_processes_give_the_products_of_one_thread(seeded_run, tmp_path):
    """The same site-day with ``threads: 2`` (each stage's instruments, and the height stage's
    times in two parts, in worker processes) stores every product bit for bit as the run on
    one thread: cloud classes, motion, heights, forecasts and their verification."""
    from bench.nightly import _seed_calibrations
    from skycast.flows.nightly import run_nightly_local
    from skycast.flows.twin import run_twin_generate_local
    from skycast.storage import nightly_state as state

    f = tiny.write_files(tmp_path / "configs")
    scene = yaml.safe_load(Path(f["scene"]).read_text())
    scene["hours"] = 0.1
    Path(f["scene"]).write_text(yaml.safe_dump(scene))
    cfg = yaml.safe_load(Path(f["config"]).read_text())
    cfg.update(threads=2, parallel="processes")
    Path(f["config"]).write_text(yaml.safe_dump(cfg))
    url = str(tmp_path / "two.zarr")
    run_twin_generate_local(f["scene"], url, tiny.DAY, 1)
    _seed_calibrations(url, tiny.SITE, tiny.DAY)
    res = run_nightly_local(url, f["config"], tiny.DAY, tiny.DAY, stages=STAGES)
    assert res["site_days"][0]["stages"]["height"] == "done"
    cps = state.checkpoints(Archive(url, "r"), tiny.SITE, tiny.DAY)
    assert cps["height"]["result"]["tiny-pair"]["times"] >= 2  # both parts hold a time
    one = state.content_digest(Archive(seeded_run["url"], "r"), tiny.SITE)
    two = state.content_digest(Archive(url, "r"), tiny.SITE)
    assert any("/products/height/" in k for k in one), sorted(one)
    differ = sorted(k for k in set(one) | set(two) if one.get(k) != two.get(k))
    # attributes may differ only by the folder their run's configs were written to
    root1, root2 = str(Path(seeded_run["url"]).parent), str(tmp_path)
    for k in [k for k in differ if k.endswith("/.attrs")]:
        g = k[:-len("/.attrs")]
        a = json.dumps(dict(Archive(seeded_run["url"], "r").root[g].attrs), sort_keys=True)
        b = json.dumps(dict(Archive(url, "r").root[g].attrs), sort_keys=True)
        if a.replace(root1, "ROOT") == b.replace(root2, "ROOT"):
            differ.remove(k)
    assert not differ, differ
