"""Small twin scenes shared by the twin tests (seeded, a few hundred px)."""

from __future__ import annotations

import pytest

from skycast.twin.scene import parse_scene

SITE = {"id": "twin-test", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}
NOON = "2024-05-01T19:50:00Z"  # sun zenith about 18 deg at the test site


def make_scene(layers=(), cameras=None, **kw):
    cams = cameras if cameras is not None else [
        {"id": "usi1", "image_size": [200, 200], "radial_k": [0.0, -0.004], "tilt_deg": 0.8,
         "tilt_azimuth_deg": 120.0, "rotation_deg": 3.0},
    ]
    return parse_scene({"id": "test", "site": SITE, "cameras": cams, "layers": list(layers),
                        "seed": 7, **kw})


LAYER = {"id": "cu", "base_height_m": 1500.0, "cover_fraction": 0.4, "optical_depth": 14.0,
         "texture_scale_m": 1500.0, "velocity_ms": [6.0, 2.0], "grid_size": 512,
         "grid_spacing_m": 25.0, "seed": 3}


@pytest.fixture(scope="module")
def cumulus_scene():
    return make_scene([LAYER])
