"""Shared fixtures. Real recorded data lives in ../shared/data (see its README for sources)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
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
    from tests.forecast_twin import build_forecast_twin

    return build_forecast_twin(tmp_path_factory.mktemp("forecast-twin"))
