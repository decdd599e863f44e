"""The README's "Your own data" quick start, run as a new user would (slow).

The package is installed, not in editable mode, into a fresh virtual environment
(``pip install --no-deps <copy of the repository>``; the dependencies come from the project's
environment through a ``.pth`` line, so no network is needed for them), and every command of the
quick start runs with that environment's ``skycast`` from an empty working folder with ``HOME``
pointed to an empty folder: the shipped configs are copied out by id, a folder of sky images
(the forecast twin's camera, exported as JPEGs with a GHI CSV, tests/forecast_twin.py) gives
masks, motion and a forecast CSV, and ``evaluate-table`` reads that CSV as it is. Checked: the
installed package is the one that runs, each step's output, and that nothing is written to the
working folder or home but what the commands were asked to write.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "*.egg-info", "__pycache__", "archive",
                                "out", ".prefect", ".pytest_cache", ".ruff_cache", ".hypothesis")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv with skycast installed from a copy of the repository (non-editable)."""
    base = tmp_path_factory.mktemp("install")
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=IGNORE)
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True
                          ).stdout.strip()
    (Path(site) / "zz_project_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    p = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(src)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    where = subprocess.run([str(py), "-c", "import skycast; print(skycast.__file__)"],
                           capture_output=True, text=True, check=True, cwd=base).stdout.strip()
    assert where.startswith(site), where  # the installed copy, not the source tree
    return venv / "bin" / "skycast"


@pytest.fixture(scope="module")
def camera_folder(forecast_twin, tmp_path_factory):
    sys.path.insert(0, str(ROOT / "bench"))
    from forecast_folder_twin import export_day

    url, _, _ = forecast_twin
    d = tmp_path_factory.mktemp("camera")
    export_day(url, "tiny", "cam", "s0", "2024-05-01", d)
    return d


def test_quick_start_from_an_empty_folder(installed, camera_folder, tmp_path, shared_data):
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_", "SKYCAST_"))}
    env.update(HOME=str(home), MPLCONFIGDIR=str(tmp_path / "mpl"),
               NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    images, ghi = camera_folder / "images", camera_folder / "ghi.csv"

    def sky(*args):
        p = subprocess.run([str(installed), *map(str, args)], cwd=work, env=env,
                           capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, f"skycast {' '.join(map(str, args))}: {p.stderr}"
        return p.stdout

    # 1. the shipped configs, by id and copied out to edit
    listed = json.loads(sky("examples", "list", "--json"))
    assert "wahrsis-ntu" in listed["configs"]["sites"]
    assert listed["installed_at"].startswith(str(installed.parents[1]))
    sky("examples", "copy", "configs")
    assert (work / "configs" / "sites" / "wahrsis-ntu.yaml").is_file()
    shutil.copy(camera_folder / "site.yaml", work / "configs" / "sites" / "my-site.yaml")
    # 2. cloud masks (palette PNGs) and overlays
    sky("detect-folder", images, "--out", "masks", "--preview", "previews")
    n = len(list(images.glob("*.jpg")))
    assert len(list((work / "masks").glob("*.png"))) == n > 10
    assert len(list((work / "previews").glob("*.jpg"))) == n
    # 3. motion: each mask advected to each horizon against persistence
    mo = json.loads(sky("motion-folder", images, "--time-pattern", "%Y-%m-%d_%H-%M-%S.jpg",
                        "--horizons", "1,2", "--json"))
    assert mo["n_images"] == n and sum(mo["n_pairs"]) > 0
    # 4. GHI forecasts at the camera, as a table
    fc = json.loads(sky("forecast-folder", images, "--time-pattern", "%Y-%m-%d_%H-%M-%S.jpg",
                        "--site", "configs/sites/my-site.yaml", "--measurements", ghi,
                        "--horizons", "1,5", "--csv", "forecast.csv", "--json"))
    assert fc["csv"]["rows"] == len(fc["forecasts"]) > 0
    human = sky("forecast-folder", images, "--time-pattern", "%Y-%m-%d_%H-%M-%S.jpg",
                "--site", "configs/sites/my-site.yaml", "--measurements", ghi,
                "--horizons", "1,5")
    assert max(len(line) for line in human.splitlines()) <= 80, human
    assert "…" not in human and human.count("skill") == 2  # headers wrap, not cut
    # 5. the table scored as it is
    ev = json.loads(sky("evaluate-table", "forecast.csv", "--json"))
    assert [h["horizon_s"] for h in ev["horizons"]] == [60, 300]
    assert all(h["n"] > 0 for h in ev["horizons"])
    text = sky("evaluate-table", "forecast.csv")
    assert max(len(line) for line in text.splitlines()) <= 80
    # 6. a shipped stereo pair by id, on the real WAHRSIS capture (Savoy et al., BSD-3-Clause)
    st = json.loads(sky("stereo", "--pair", "wahrsis", "--data", shared_data, "--time",
                        "2015-10-29T04:58:01Z", "--method", "sgbm", "--json"))
    assert 400 < st["height_p50_m"] < 1500  # published sparse-stereo mean 725 m
    # 7. a shipped siting study by id, its sensor file read under --data
    si = json.loads(sky("siting", "hope-melpitz-10", "--out", "siting", "--data", shared_data,
                        "--generations", "2", "--population", "8", "--json"))
    assert (work / "siting" / "report.html").is_file()
    fronts = [f for f in si["files"] if f.startswith("pareto_p")]
    assert fronts and all(len((work / "siting" / f"{f}").read_text().splitlines()) > 1
                          for f in fronts if f.endswith(".csv"))
    # 8. nightly serve without a server refuses at once, naming the command that starts one
    p = subprocess.run([str(installed), "nightly", "serve", "--archive", "a.zarr", "--config",
                        "example"], cwd=work, env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "prefect server start" in p.stderr, p.stderr
    made = {p.name for p in work.iterdir()}
    assert made == {"configs", "masks", "previews", "forecast.csv", "siting"}, made
    assert not any(home.iterdir()), list(home.iterdir())
