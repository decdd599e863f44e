"""A calibration stored as seeded from the twin's true camera (``bench/nightly.py
--seed-calibration``, issue 21) marks what is made with it: the detection product (its sky
mask), the stereo heights and the motion are written under ``_truth`` names
(``cloud_class/<id>_truth``, ``height/<pair>_truth``, ``motion/<id>_truth``) and carry
``truth_assisted: ["calibration"]`` and say so in words; the same steps with a blind calibration
write the ordinary names and carry no mark. (The whole nightly chain on a tiny twin:
tests/flows/test_nightly_seeded.py.)"""

from __future__ import annotations

import pytest
import yaml

from skycast.storage.archive import Archive


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    from stereo_pair_files import write_twin_archive

    root = tmp_path_factory.mktemp("seeded")
    info = write_twin_archive(str(root / "twin.zarr"))
    pair = {**info["pair"], "cloud_mask": {"source": "rbr"}}  # a blind mask
    p = root / "pair.yaml"
    p.write_text(yaml.safe_dump(pair))
    return {**info, "url": str(root / "twin.zarr"), "pair_path": str(p)}


def _reseed(url: str, site: str, cam: str, seeded: bool) -> None:
    """Store cam's calibration again (same validity start: it replaces the first), seeded or not."""
    from skycast.storage.calibrations import list_calibrations, load_calibration, store_calibration

    model, entry = load_calibration(url, site, cam)
    assert len(list_calibrations(url, site, cam)) == 1
    store_calibration(url, site, cam, model, valid_from=entry["valid_from"],
                      metrics={"rmse_px": 0.3}, source="test",
                      truth_assisted=["calibration"] if seeded else None)


@pytest.mark.parametrize("seeded", [False, True])
def test_detection_and_heights_carry_a_seeded_calibration(archive, seeded):
    from skycast.tasks.detect import detect_slots, finish_detect, plan_detect
    from skycast.tasks.height import stereo_once, write_heights_records

    url, site = archive["url"], archive["site"]
    _reseed(url, site, "cam1", seeded)
    plan = plan_detect(url, site, "cam1", "2024-05-01", "2024-05-01", method="rbr",
                       overwrite=True)
    for b in plan["blocks"]:
        detect_slots(url, site, "cam1", b, method="rbr")
    fin = finish_detect(url, site, "cam1", method="rbr")
    cls_name = "cloud_class/cam1_truth" if seeded else "cloud_class/cam1"
    assert plan["product"] == fin["product"] == cls_name
    attrs = Archive(url, "r").product(site, cls_name).attrs
    assert fin["camera_source"] == attrs["camera_source"] == "calibration"
    rec = stereo_once(archive["pair_path"], archive["times"][0], archive=url)
    res = write_heights_records(url, archive["pair_path"], [rec], images_archive=url)
    hattrs = Archive(url, "r").product(site, res["product"]).attrs
    assert res["product"] == ("height/twin-archive_truth" if seeded else "height/twin-archive")
    assert ("truth_assisted" in rec) == seeded
    from skycast.tasks.motion import estimate_block, finish_motion, plan_motion

    recs = [r for b in plan_motion(url, site, "cam1", block_size=2)
            for r in estimate_block(url, site, "cam1", b, method="ncc", height_m=1800.0)]
    mot = finish_motion(url, site, "cam1", recs, method="ncc", height_m=1800.0,
                        height_source="configured")
    if seeded:
        assert mot["product"] == "motion/cam1_truth" and mot["truth_assisted"] == ["calibration"]
        assert fin["truth_assisted"] == ["calibration"] == res["truth_assisted"]
        for a in (attrs, hattrs):
            assert a["truth_assisted"] == '["calibration"]', a
            assert "TRUTH-ASSISTED" in a["truth_note"] and "seeded" in a["truth_note"]
    else:
        assert mot["product"] == "motion/cam1" and "truth_assisted" not in mot
        assert "truth_assisted" not in fin and "truth_assisted" not in res
        assert "truth_assisted" not in attrs and "truth_assisted" not in hattrs
