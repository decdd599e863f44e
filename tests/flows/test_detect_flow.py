"""``skycast detect`` over a twin archive: clear-sky library build, product layout, provenance,
resume from the ledger, the Prefect flow and the report section."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.flows.detect import report_section, run_detect_local
from skycast.flows.twin import run_twin_generate_local
from skycast.storage.archive import Archive

SITE = "tiny-site"
BASE = {
    "id": "tiny",
    "site": {"id": SITE, "latitude": 32.88, "longitude": -117.23, "altitude_m": 120},
    "cadence_s": 60, "start_hour_utc": 19.0, "hours": 0.1, "seed": 3,
    "cameras": [
        {"id": "u1", "kind": "usi", "image_size": [64, 64]},
        {"id": "t1", "kind": "tsi", "image_size": [64, 48], "position_enu_m": [300, 0, 0]},
    ],
    "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}],
}
CLOUDY = {"layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4,
                      "grid_size": 256, "seed": 1}]}


@pytest.fixture(scope="module")
def twin_archive(tmp_path_factory):
    d = tmp_path_factory.mktemp("detect")
    clear, cloudy = d / "clear.yaml", d / "cloudy.yaml"
    clear.write_text(yaml.safe_dump(BASE))
    cloudy.write_text(yaml.safe_dump({**BASE, **CLOUDY}))
    url = str(d / "a.zarr")
    run_twin_generate_local(str(clear), url, "2024-05-01", 1)
    run_twin_generate_local(str(cloudy), url, "2024-05-02", 1)
    return url


def test_detect_builds_library_and_writes_product(twin_archive):
    res = run_detect_local(twin_archive, SITE, "u1", "2024-05-02", "2024-05-02",
                           csl_days="2024-05-01..2024-05-01")
    assert res["csl"]["clear_source"] == "sensors" and res["csl"]["version"] == 1
    assert res["csl"]["source_days"] == ["2024-05-01"]
    assert res["method"] == "csl" and res["written"] == 7
    # no calibration stored: the instrument config's nominal camera, never the twin's truth
    assert res["calibration_id"] == "nominal"
    arc = Archive(twin_archive, "r")
    ds = arc.product(SITE, "cloud_class/u1")
    img = arc.root[f"{SITE}/images/u1/image"]
    assert ds["cloud_class"].shape == img.shape[:3]  # the cube's own slots
    assert arc.root[f"{SITE}/products/cloud_class/u1/cloud_class"].chunks == (1, 64, 64)
    done = arc.product_ledger(SITE, "cloud_class/u1").done_mask()
    assert done.sum() == 7 and not done[:7].any()  # the clear day was not asked for
    cls = ds["cloud_class"].values[done]
    truth = arc.product(SITE, "truth_cloud_class/u1")["cloud_class"].values[done]
    assert set(np.unique(cls)) <= {0, 1, 2, 255}
    assert np.all(cls[truth == 255] == 255)
    cf = ds["cloud_fraction"].values[done]
    assert np.all((cf >= 0) & (cf <= 1))
    tf = ((truth == 1) | (truth == 2)).sum(axis=(1, 2)) / (truth != 255).sum(axis=(1, 2))
    assert np.abs(cf - tf).mean() < 0.15  # cloud fraction near the truth's
    assert ds.attrs["method"] == "csl" and ds.attrs["csl_version"] == 1
    prov = json.loads(ds.attrs["provenance"])
    assert prov["calibration_id"] == "nominal" and prov["csl_version"] == 1
    assert ds.attrs["camera_source"] == prov["camera_source"] == "nominal"
    lib = arc.product(SITE, "csl/u1")
    assert lib.attrs["version"] == 1 and list(lib.attrs["source_days"]) == ["2024-05-01"]
    # the obstruction mask is stored with the library: a clear day of 7 images gives only
    # the dark rule, and the twin camera has no obstruction
    assert res["csl"]["obstruction"]["rules"] == ["dark"]
    assert lib["static_obstruction"].shape == (64, 64) and not lib["static_obstruction"].any()
    # a rerun finds every image done; a refresh with the same day keeps the version
    again = run_detect_local(twin_archive, SITE, "u1", "2024-05-02", "2024-05-02",
                             csl_days="2024-05-01..2024-05-01")
    assert again["written"] == 0 and again["csl"]["version"] == 1


def test_tsi_learned_and_shadowband(twin_archive):
    res = run_detect_local(twin_archive, SITE, "t1", "2024-05-02", "2024-05-02",
                           method="learned")
    assert res["written"] == 7
    arc = Archive(twin_archive, "r")
    done = arc.product_ledger(SITE, "cloud_class/t1").done_mask()
    cls = arc.product(SITE, "cloud_class/t1")["cloud_class"].values[done]
    truth = arc.product(SITE, "truth_cloud_class/t1")["cloud_class"].values[done]
    # the band and the outside of the mirror are not sky in both
    assert (cls[truth == 255] == 255).mean() > 0.97


def test_csl_without_library_is_a_clear_error(twin_archive):
    from skycast.errors import BadInputError

    with pytest.raises(BadInputError, match="clear-sky library"):
        run_detect_local(twin_archive, SITE, "t1", method="csl")


def test_cli_json_and_report(twin_archive):
    from skycast.tasks.detect import build_csl

    build_csl(twin_archive, SITE, "u1", "2024-05-01", "2024-05-01")  # idempotent
    r = CliRunner().invoke(app, ["detect", "--archive", twin_archive, "--site", SITE,
                                 "--instrument", "u1", "--overwrite", "--start", "2024-05-02",
                                 "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["results"][0]["written"] == 7
    sec = report_section(twin_archive, SITE, ["u1"], max_images=3)
    assert sec["title"] == "Cloud detection"
    assert len(sec["tables"]["summary"]) == 1
    tab = sec["tables"]["methods_u1"]
    assert "error" not in tab, tab.to_dict()
    assert {"csl", "learned", "hyta", "rbr"} <= set(tab["method"])
    assert tab["binary_accuracy"].between(0, 1).all()
    cap = sec["figures"]["detect_u1"].caption
    assert cap.startswith("u1 at ") and "clear sky blue, thin cloud yellow" in cap
    bad = CliRunner().invoke(app, ["detect", "--archive", twin_archive, "--site", "nope"])
    assert bad.exit_code == 2 and "has no site 'nope'" in bad.output


@pytest.mark.slow
def test_prefect_flow(twin_archive):
    from prefect.testing.utilities import prefect_test_harness

    from skycast.flows.detect import run_detect

    with prefect_test_harness():
        res = run_detect(twin_archive, SITE, "u1", "2024-05-02", "2024-05-02",
                         overwrite=True, workers=1)
    assert res["written"] == 7 and res["method"] == "csl"


def test_stored_obstruction_mask_is_not_sky(twin_archive):
    """An obstruction mask stored with the library makes those pixels 255 in the product."""
    arc = Archive(twin_archive, "r")
    lib = arc.product(SITE, "csl/u1").load()
    planted = np.zeros((64, 64), np.uint8)
    planted[28:36, 0:14] = 1  # a building on the western rim
    lib["static_obstruction"] = (("y", "x"), planted, lib["static_obstruction"].attrs)
    Archive(twin_archive, "a").write_product(SITE, "csl/u1", lib)
    res = run_detect_local(twin_archive, SITE, "u1", "2024-05-02", "2024-05-02",
                           overwrite=True)
    assert res["written"] == 7 and res["method"] == "csl"
    arc = Archive(twin_archive, "r")
    done = arc.product_ledger(SITE, "cloud_class/u1").done_mask()
    cls = arc.product(SITE, "cloud_class/u1")["cloud_class"].values[done]
    truth = arc.product(SITE, "truth_cloud_class/u1")["cloud_class"].values[done]
    block = planted.astype(bool)
    assert (cls[:, block] == 255).all()
    open_sky = ~block & (truth != 255).all(axis=0)
    assert (cls[:, open_sky] != 255).mean() > 0.97
