"""The ``skycast ingest`` / ``skycast info`` commands (SIGKILLs: ``test_sigkill.py``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.storage.archive import Archive

ROOT = Path(__file__).resolve().parents[2]

SITE_YAML = "id: syn\nlatitude: 32.9\nlongitude: -117.2\naltitude: 100\ncamera_timezone: UTC+08:00\n"
INST_YAML = (
    "id: cam\nsite: syn\nimage_size: [240, 180]\n"
    "filename_time_regex: '(?P<ts>\\d{8}_\\d{6})'\nfilename_time_format: '%Y%m%d_%H%M%S'\n"
)


def _setup(tmp_path: Path, n: int) -> tuple[Path, Path, Path, list[np.ndarray]]:
    (tmp_path / "site.yaml").write_text(SITE_YAML)
    (tmp_path / "inst.yaml").write_text(INST_YAML)
    src = tmp_path / "imgs"
    src.mkdir()
    rng = np.random.default_rng(0)
    arrays = []
    for i in range(n):
        a = rng.integers(0, 256, (180, 240, 3), dtype=np.uint8)
        Image.fromarray(a).save(src / f"cam_20240601_{12 + i // 60:02d}{i % 60:02d}00.png",
                                compress_level=0)
        arrays.append(a)
    return src, tmp_path / "site.yaml", tmp_path / "inst.yaml", arrays


def _cmd(src, site, inst, url):
    return [sys.executable, "-m", "skycast.flows.cli", "ingest", "images", str(src), "--archive", url,
            "--site-config", str(site), "--instrument-config", str(inst)]


def test_cli_sensors_and_info(tmp_path, shared_data):
    runner = CliRunner()
    url = str(tmp_path / "s.zarr")
    irr = shared_data / "irradiance"
    r = runner.invoke(app, ["ingest", "sensors", str(irr / "hope-melpitz" / "hope_melpitz_1s.h5"),
                            "-a", url, "--new-site", "--network-config",
                            str(ROOT / "configs" / "sensors" / "hope-melpitz.yaml")])
    assert r.exit_code == 0, r.output
    assert "3601 times x 50 stations (ghi) -> melpitz/hope-melpitz" in r.output
    r = runner.invoke(app, ["ingest", "sensors", str(irr / "pv-plant" / "sample_plant_1.h5"),
                            "-a", url, "--site", "plant", "--network", "pv", "--new-site"])
    assert r.exit_code == 1 and "NaN value in 'current'" in r.output
    r = runner.invoke(app, ["ingest", "sensors", str(irr / "pv-plant" / "sample_plant_1.h5"),
                            "-a", url, "--site", "plant", "--network", "pv", "--new-site",
                            "--skip-bad"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["info", url], env={"COLUMNS": "200"})  # one line per cell
    assert r.exit_code == 0, r.output
    assert "hope-melpitz" in r.output and "221 stations: current" in r.output
    assert "quarantined plant" in r.output
    narrow = runner.invoke(app, ["info", url], env={"COLUMNS": None})  # 80 columns: cells wrap
    assert narrow.exit_code == 0 and "221" in narrow.stdout
    assert max(len(ln) for ln in narrow.stdout.splitlines()) <= 80, narrow.stdout
    r = runner.invoke(app, ["info", str(tmp_path / "missing.zarr")])
    assert r.exit_code == 2 and "no skycast archive" in r.output  # a missing path: usage


def test_cli_bad_config_named(tmp_path):
    src, site, inst, _ = _setup(tmp_path, 1)
    inst.write_text(INST_YAML + "exposure_tmes_s: [0.1]\n")
    r = CliRunner().invoke(app, ["ingest", "images", str(src), "-a", str(tmp_path / "a.zarr"),
                                 "--site-config", str(site), "--instrument-config", str(inst)])
    assert r.exit_code == 1
    assert "inst.yaml" in r.output and "unknown key 'exposure_tmes_s'" in r.output


@pytest.mark.slow
def test_prefect_flow_on_local_dask(tmp_path):
    """The Prefect flow on the temporary local server and a local Dask cluster (2 workers)."""
    src, site, inst, arrays = _setup(tmp_path, 6)
    url = str(tmp_path / "p.zarr")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PREFECT_HOME": str(tmp_path / "prefect")}
    out = subprocess.run(_cmd(src, site, inst, url) + ["--engine", "prefect", "--workers", "2"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]
    assert "6 written, 0 already done, 0 quarantined" in out.stdout
    ds = Archive(url, "r").images("syn", "cam")
    assert ds.sizes["time"] == 6
    np.testing.assert_array_equal(ds.image.isel(time=5).values, arrays[5])


def test_ingest_sensors_creates_only_the_site_it_is_asked_for(tmp_path):
    """Issue 25, item 1 ("a verb never creates what it was not asked to create"): ``ingest
    sensors --site S`` of a site the archive lacks is a usage error naming ``--site`` and the
    two ways to create it, and leaves no archive behind; ``--site-config`` creates the site with
    its config in the ingest's one commit, and the site is then used as it is."""
    (tmp_path / "site.yaml").write_text(SITE_YAML)
    csv = tmp_path / "pyr.csv"
    csv.write_text("time,st1\n2024-06-01T12:00:00Z,500\n2024-06-01T12:01:00Z,510\n")
    url = str(tmp_path / "a.zarr")
    base = ["ingest", "sensors", str(csv), "-a", url, "--network", "net", "--site", "syn"]
    r = CliRunner().invoke(app, base)
    assert r.exit_code == 2, r.output
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(err) == 1 and "--site" in err[0] and "has no site 'syn'" in err[0], err
    assert "--site-config" in err[0] and "--new-site" in err[0]
    assert not Path(url).exists()
    r = CliRunner().invoke(app, [*base, "--site-config", str(tmp_path / "site.yaml")])
    assert r.exit_code == 0, r.output
    arc = Archive(url, "r")
    assert arc.sites() == ["syn"] and arc.site_config("syn").latitude == pytest.approx(32.9)
    msgs = [s.message for s in arc.repo.ancestry(branch="main")]
    assert msgs == ["ingest sensors syn/net", "create skycast archive",
                    "Repository initialized"], msgs  # the site is in the ingest's one commit
    r = CliRunner().invoke(app, base)  # the site exists now: no option needed
    assert r.exit_code == 0, r.output
