"""The truth-removal check on a tiny twin (issue 21; bench/truth_removal.py runs it on the demo's
scenes): calibrate and reprocess an archive and its copy without the twin's ground truth; both
runs finish, and every product array without ``truth`` in its path is equal in both. This is
what "no stage reads truth unless it is named" means, and it also checks determinism (two runs
on the same inputs give the same arrays)."""

from __future__ import annotations

from bench.truth_removal import check


def test_products_are_the_same_without_the_twins_truth(tmp_path):
    res = check(tmp_path, quick=True)
    removed = {p.rsplit("/", 1)[-1] for p in res["removed"]}
    assert {"truth_camera", "truth_cloud_class", "truth_ceilometer", "ghi_true",
            "kt_true"} <= removed
    for run in res["runs"].values():
        assert run["ok"], run
        assert run["calibrate"]["calibrate"] == "done"
    cmp_ = res["comparison"]
    assert cmp_["only_first"] == [] and cmp_["only_second"] == [], cmp_
    assert cmp_["different"] == [], cmp_["different"]
    # what the products say about themselves (sources, methods, camera_source) is the same too,
    # and no attribute outside the ledgers holds a wall-clock time
    at = cmp_["attrs"]
    assert at["only_first"] == [] and at["only_second"] == [] and at["different"] == [], at
    assert at["equal"] > 100
    # every stage wrote its products for every camera, the TSI's (nominal camera) included
    names = {p.split("/")[0] + "/" + p.split("/")[1] for p in _paths(tmp_path)}
    for want in ("cloud_class/u1", "cloud_class/u2", "cloud_class/t1", "motion/u1",
                 "motion/t1", "height/tiny-pair", "forecast/u1", "forecast/u2",
                 "forecast_verification/u1"):
        assert want in names, (want, sorted(names))
    assert res["ok"] and cmp_["equal"] == cmp_["n_first"] > 50
    # the USIs map with their blind calibration, the TSI (no sun fit) with its nominal geometry
    attrs = _attrs(tmp_path)
    for name, src in (("cloud_class/u1", "calibration"), ("motion/u2", "calibration"),
                      ("forecast/u1", "calibration"), ("cloud_class/t1", "nominal"),
                      ("motion/t1", "nominal")):
        assert attrs[name].get("camera_source") == src, (name, attrs[name])
        assert "truth_assisted" not in attrs[name], (name, attrs[name])


def _paths(tmp_path):
    from skycast.storage.archive import Archive
    from skycast.storage.truth import product_arrays

    return product_arrays(Archive(str(tmp_path / "without-truth.zarr"), "r"), "tiny-site")


def _attrs(tmp_path):
    from skycast.storage.archive import Archive
    from skycast.storage.truth import product_attrs

    return product_attrs(Archive(str(tmp_path / "without-truth.zarr"), "r"), "tiny-site")
