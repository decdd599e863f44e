"""Characterisation of a twin camera against its planted truth (seed section 2.5).

The lab (tests/conftest.py ``twin_lab``) is written by ``skycast.tasks.twin_lab`` as a lab
would write a real camera's stacks, and read back through the lab-folder contract.
"""

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from skycast.errors import BadInputError
from skycast.tasks.characterise import LabOptions, characterise_lab, finish_run
from skycast.tasks.characterise_demo import compare_ingest

OPTS = LabOptions(bayer="RGGB", ad_halves=True)


@pytest.fixture(scope="module")
def lab_run(twin_lab):
    run = characterise_lab(twin_lab, OPTS)
    truth = json.loads((twin_lab / "truth.json").read_text())
    return twin_lab, run, truth


def test_acceptance_figures_against_the_planted_truth(lab_run):
    lab, run, truth = lab_run
    r = run.results
    # gain and read noise within 2 % (issue acceptance)
    assert r["gain_e_per_count"] == pytest.approx(truth["gain_e_per_count"], rel=0.02)
    assert r["read_noise_counts"] == pytest.approx(truth["read_noise_counts"], rel=0.02)
    assert r["flat"]["read_noise_ptc_counts"] == pytest.approx(3.6, rel=0.03)
    # PRNU within 0.1 percentage point
    assert abs(r["prnu_percent"] - truth["prnu_percent"]) < 0.1
    # hot pixels: >= 95 % of the planted found, under 1 % false alarms
    hot = np.load(lab / "truth" / "hot.npy")
    det = run.objects["dark"].hot
    assert (det & hot).sum() >= 0.95 * hot.sum()
    assert (det & ~hot).sum() < 0.01 * max(det.sum(), 1)
    # the linear window within 5 % of the planted one at each end (not the seed's 409-3686)
    lo, hi = r["linear_window_counts"]
    tlo, thi = truth["linear_window_counts"]
    assert lo == pytest.approx(tlo, rel=0.05) and hi == pytest.approx(thi, rel=0.05)
    assert r["linear_window_source"] == "linearity"
    # stray light mean within 1 percentage point (on the pixels measured, and overall)
    sl = run.objects["stray_light"]
    tf = np.load(lab / "truth" / "stray_fraction.npy")
    assert abs(sl.mean_fraction - np.nanmean(tf[sl.mask])) < 0.01
    assert abs(r["stray_light_mean_fraction"] - truth["stray_light_mean_fraction"]) < 0.01
    # spots along the solar principal plane where they were planted (opposite the sun)
    for k in (-1.0, -0.5):
        assert min(abs(p - k) for p in sl.plane["peaks_u"]) < 0.1
    # the rest, against truth
    assert r["bias_counts"] == pytest.approx(truth["bias_counts"], abs=0.2)
    assert r["dark_current_counts_per_s"] == pytest.approx(truth["dark_current_counts_per_s"],
                                                           rel=0.05)
    assert r["full_well_e"] == pytest.approx(truth["saturation_e"], rel=0.03)
    assert r["dynamic_range_db"] == pytest.approx(truth["dynamic_range_db"], abs=0.5)
    np.testing.assert_allclose(r["color_correction_matrix"], truth["color_correction_matrix"],
                               atol=0.02)
    assert r["hdr_noise"]["hdr_noise_over_model_median"] == pytest.approx(1.0, abs=0.1)
    # the flat reference is what a uniform flat field measures (PRNU x vignetting x halves)
    flat_true = np.load(lab / "truth" / "flat.npy")
    assert np.median(np.abs(run.objects["flat"].flat / flat_true - 1)[~hot]) < 0.005


def test_ingest_with_references_beats_ingest_without(lab_run, tmp_path):
    lab, run, _ = lab_run
    res = compare_ingest(lab, run, str(tmp_path / "without.zarr"), str(tmp_path / "with.zarr"))
    w, wo = res["with"], res["without"]
    print("ingest error vs true radiance: without references", wo, "with", w)
    assert w["median_abs_rel_error"] < 0.6 * wo["median_abs_rel_error"]
    assert w["smooth"]["median_abs_rel_error"] < 0.02 < wo["smooth"]["median_abs_rel_error"]
    assert w["smooth"]["rbr_median_abs_rel_error"] < 0.03 < wo["smooth"][
        "rbr_median_abs_rel_error"]
    inst = res["instrument_with"]
    assert inst["dark_reference"] == "archive:dark" and inst["flat_reference"] == "archive:flat"
    from skycast.storage.archive import Archive

    prov = json.loads(Archive(str(tmp_path / "with.zarr"), "r").images(
        "twin-lab", "lab-usi")["provenance"].values[0])
    assert prov["dark_reference_id"].startswith("twin-lab/lab-usi/dark/")


def test_references_versions_and_exported_config(lab_run, tmp_path):
    lab, run, _ = lab_run
    url = str(tmp_path / "refs.zarr")
    out = finish_run(run, OPTS, archive=url, site="twin-lab", instrument="lab-usi",
                     valid_from=pd.Timestamp("2024-01-01", tz="UTC"),
                     export_dir=str(tmp_path / "export"),
                     instrument_config=str(lab / "instrument.yaml"),
                     write_config=str(tmp_path / "inst.yaml"),
                     report_dir=str(tmp_path / "report"))
    assert set(out["references"]) >= {"dark", "flat", "linearity", "ptc", "stray_light",
                                      "colour"}
    from skycast.storage.configs import load_config
    from skycast.storage.references import load_reference

    inst = load_config(tmp_path / "inst.yaml", "instrument")
    lo, hi = out["linear_window_counts"]
    assert inst.linear_window == pytest.approx((lo / 4095, hi / 4095), abs=1e-4)
    assert inst.dark_reference == out["exported"]["dark"]
    assert np.load(inst.dark_reference).shape == (3, 160, 160)
    ds, entry = load_reference(url, "twin-lab", "lab-usi", "dark")
    assert ds["coef"].shape == (3, 160, 160)
    assert entry["metrics"]["hot_pixels"] == run.results["hot_pixels"]
    html = (tmp_path / "report" / "characterisation.html").read_text()
    assert "linear window" in html and "stray_light.png" in html
    assert (tmp_path / "report" / "ptc.png").stat().st_size > 1000


def test_lab_bad_input_names_the_file(twin_lab, tmp_path):
    d = tmp_path / "dark"
    shutil.copytree(twin_lab / "dark", d)
    from skycast.storage.lab_frames import write_lab_frame

    write_lab_frame(d, 1, 2, np.full((160, 160), 4095, np.uint16))  # a saturated dark
    with pytest.raises(BadInputError, match=r"1ms_02.png: dark frame has 1e\+02 % of its "
                                            r"pixels at the full scale"):
        characterise_lab(None, OPTS, folders={"dark": d})
    with pytest.raises(BadInputError, match="no stack folders"):
        characterise_lab(tmp_path / "dark", OPTS)
