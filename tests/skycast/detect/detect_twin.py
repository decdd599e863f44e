"""Tiny twin frames for the detection tests (seeded, 120 px, a handful of times)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.twin.scene import parse_scene

SITE = {"id": "twin-test", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}
CU = {"id": "cu", "base_height_m": 1400.0, "cover_fraction": 0.4, "optical_depth": 15.0,
      "texture_scale_m": 4000.0, "velocity_ms": [6.0, 3.0], "grid_size": 256,
      "grid_spacing_m": 25.0, "seed": 5}


def scene(layers=(), haze=0.1, size=120, stray=0.05):
    cams = [{"id": "usi1", "image_size": [size, size], "rotation_deg": 3.0}]
    return parse_scene({"id": "t", "site": SITE, "cameras": cams, "layers": list(layers),
                        "seed": 3, "aerosol": {"haze": haze, "stray_light": stray}})


def render(sc, times):
    """[(state, linear radiance image, truth classes, view)] (HDR chain skipped: radiance)."""
    from skycast.twin.generate import render_frame
    from skycast.twin.render import prepare_camera
    from skycast.twin.world import TwinWorld

    w = TwinWorld(sc)
    v = prepare_camera(sc.cameras[0])
    out = []
    for t in times:
        st = w.state(pd.Timestamp(t))
        fr = render_frame(v, st, sc, keep_radiance=True)
        rad = fr.radiance.copy()
        rad[~v.valid] = np.nan
        out.append((st, rad, fr.cloud_class, v))
    return out


CLEAR_TIMES = pd.date_range("2024-05-01 16:00", "2024-05-01 23:00", freq="60min", tz="UTC")
