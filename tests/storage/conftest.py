"""Fixtures shared by the storage tests."""

from __future__ import annotations

import uuid

import pytest


@pytest.fixture(params=["local", "memory"])
def url(request, tmp_path):
    """An archive URL on a local folder and on fsspec's in-memory filesystem."""
    if request.param == "local":
        return str(tmp_path / "a.zarr")
    return f"memory://{uuid.uuid4().hex}.zarr"
