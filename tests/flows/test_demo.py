"""The demo job (README's first command)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _subset(shared_data: Path, tmp: Path) -> Path:
    """A data folder with the two small real sensor files the demo reads."""
    for rel in ("irradiance/hope-melpitz/hope_melpitz_1s.h5",
                "irradiance/pvlib-tests/midc_20181014.txt"):
        dst = tmp / "data" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(shared_data / rel, dst)
    return tmp / "data"


def test_demo_real_sensors_on_prefect_and_dask(shared_data, tmp_path):
    """Real-data stages run as Prefect subflows on a local Dask cluster and land in the archive."""
    from prefect.testing.utilities import prefect_test_harness

    from skycast.flows.demo import run_demo
    from skycast.storage.archive import Archive

    data = _subset(shared_data, tmp_path)
    url = str(tmp_path / "a.zarr")
    with prefect_test_harness(server_startup_timeout=180):
        stages, _ = run_demo(url, str(data), scene=None, n_workers=1, science=False)
    assert stages["sensors/melpitz/hope-melpitz"]["stations"] == 50
    assert stages["sensors/melpitz/hope-melpitz"]["times"] == 3601  # 1 Hz, 09:15-10:15 UTC
    assert stages["sensors/midc-bms/midc"]["times"] == 1440
    ds = Archive(url, "r").sensors("melpitz", "hope-melpitz")
    ghi = ds["ghi"].values
    assert ds["ghi"].attrs["units"] == "W m-2"
    # the data README: broken cumulus, GHI 37-1103 W m-2
    assert 30 < float(ghi.min()) < 45 and 1095 < float(ghi.max()) < 1110


@pytest.mark.slow
@pytest.mark.timeout(1500)  # the demo's budget is 10 min on 2 free cores; CI machines are shared
def test_demo_command_end_to_end(shared_data, tmp_path):
    """`skycast demo` as a user runs it: twin, calibration, real data, report and figures."""
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "skycast.flows.cli", "demo", "--archive", str(tmp_path / "d.zarr"),
         "--data", str(shared_data), "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    stages = json.loads((out / "stages.json").read_text())["stages"]
    assert stages["twin"]["images_written"] == 3 * 181
    assert stages["images/wahrsis4"]["written"] == 1
    assert (out / "report.md").is_file() and (out / "preview_twin-ucsd_usi1.png").is_file()
    cameras = ["twin-ucsd_tsi1", "twin-ucsd_usi1", "twin-ucsd_usi2", "wahrsis-ntu_wahrsis3",
               "wahrsis-ntu_wahrsis4"]
    got = _check_in_browser(out, [f"preview_{c}.png" for c in cameras], tmp_path,
                            "demo_report.png")
    acc = next(t for t in got["tables"] if t["caption"].startswith("Accuracy"))
    assert acc["body_rows"] == 2  # usi1, usi2; the TSI-like camera is a note (shadowband)
    # docs/CALIBRATION.md: the twin's cameras are recovered to a fraction of a pixel
    assert float(acc["first_row"][4]) < 0.5


def _check_in_browser(out: Path, previews: list[str], tmp_path: Path, shot_name: str) -> dict:
    """Open out/report.html in headless Chromium: every figure decoded, every table laid out."""
    import report_browser

    if report_browser.chromium() is None:
        pytest.skip("CHROMIUM NOT INSTALLED: report.html was not opened in a browser "
                    "(apt-get install -y chromium; .ci/run installs it)")
    got = report_browser.rendered(out / "report.html")
    assert got["resources"] == []
    names = [i["name"] for i in got["images"]]
    assert [n for n in names if n.startswith("preview_")] == previews
    assert any(n.startswith("series_melpitz") for n in names)
    for img in got["images"]:
        assert img["png_data_uri"] and img["natural_w"] > 0 and img["natural_h"] > 0, img
        assert (out / img["name"]).is_file()
    assert {t["section"] for t in got["tables"]} >= {"stages", "archive"}
    assert all(t["shown_h"] > 0 and t["body_rows"] > 0 for t in got["tables"])
    shot = report_browser.screenshot(out / "report.html",
                                     report_browser.artifact_path(tmp_path, shot_name),
                                     height_px=min(int(got["page_h"]), 9000))
    print(f"screenshot of the demo report: {shot}")
    return got


@pytest.mark.slow
def test_demo_command_without_twin(shared_data, tmp_path):
    """`skycast demo --no-twin` writes the same report, saying there is no twin to compare with."""
    out = tmp_path / "out"
    data = _subset(shared_data, tmp_path)
    for rel in ("wahrsis-stereo/wahrsis3",):
        shutil.copytree(shared_data / rel, data / rel)
    proc = subprocess.run(
        [sys.executable, "-m", "skycast.flows.cli", "demo", "--no-twin", "--archive",
         str(tmp_path / "d.zarr"), "--data", str(data), "--out", str(out), "--workers", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    got = _check_in_browser(out, ["preview_wahrsis-ntu_wahrsis3.png"], tmp_path,
                            "demo_report_no_twin.png")
    assert "Calibration: evaluation against truth (the twin's true cameras)" in got["sections"]
    assert not any(t["section"].startswith("calibration") for t in got["tables"])
    assert "--no-twin" in (out / "report.md").read_text()
