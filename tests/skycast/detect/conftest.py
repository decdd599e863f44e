"""Session fixtures of the detection tests (helpers in detect_twin.py)."""

from __future__ import annotations

import pytest
from detect_twin import CLEAR_TIMES, render, scene


@pytest.fixture(scope="session")
def clear_frames():
    return render(scene(), CLEAR_TIMES)


@pytest.fixture(scope="session")
def library(clear_frames):
    from skycast.detect.csl import empty_library

    lib = empty_library("usi1", "linear")
    for st, img, cls, v in clear_frames[::2]:
        lib.add_image(img, v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg, st.sun_azimuth_deg,
                      sky=cls != 255, day="2024-05-01")
    return lib
