"""Shared fixtures. Real recorded data lives in ../shared/data (see its README for sources)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# pytest puts this folder on sys.path (rootdir conftest), where tests/skycast would shadow the
# installed package as a namespace package: import the real one first without this folder, then
# put it back (helpers such as tests/report_browser.py are imported from it).
_SAVED_PATH = list(sys.path)
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]
import skycast  # noqa: E402,F401

sys.path[:] = _SAVED_PATH

SHARED_DATA = Path(os.environ.get("SKYCAST_SHARED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of the real data folder; tests needing it are skipped loudly if it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} not present (set SKYCAST_SHARED_DATA)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def configs_dir() -> Path:
    return ROOT / "configs"


@pytest.fixture(scope="session")
def forecast_twin(tmp_path_factory):
    """A small twin archive for the forecast stage: an HDR and a TSI-like camera in a plant,
    six pyranometers, a ceilometer; 20 min at 30 s; motion products of both cameras; the domain
    YAML. Returns ``(archive_url, domain_path, folder)`` (tests/forecast_twin.py)."""
    from forecast_twin import build_forecast_twin

    return build_forecast_twin(tmp_path_factory.mktemp("forecast-twin"))


@pytest.fixture(scope="session")
def twin_lab(tmp_path_factory) -> Path:
    """A small characterisation lab of the twin (configs/twin/characterise.yaml at 160 x 160
    px with fewer repeats), written once per session as a lab would: returns the lab root."""
    import yaml

    from skycast.tasks.twin_lab import generate_lab

    cfg = yaml.safe_load((ROOT / "configs" / "twin" / "characterise.yaml").read_text())
    cfg["camera"]["image_size"] = [160, 160]
    cfg["sensor"]["hot_pixel_fraction"] = 0.002  # 51 hot pixels
    cfg["dark"]["exposure_times_ms"] = cfg["dark"]["exposure_times_ms"][::2]  # 13 times
    for k, n in (("dark", 5), ("flat", 5), ("linearity", 3), ("hdr", 5), ("stray", 1),
                 ("colour", 1)):
        cfg[k]["repeats"] = n
    cfg["sky"]["times_utc"] = cfg["sky"]["times_utc"][:2]
    root = tmp_path_factory.mktemp("twin-lab")
    scene = root / "scene.yaml"
    scene.write_text(yaml.safe_dump(cfg))
    generate_lab(str(scene), str(root / "lab"))
    return root / "lab"
