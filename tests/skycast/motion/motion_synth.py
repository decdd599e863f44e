"""Synthetic truth for the motion tests: textured fields with known shifts, a tiny twin sky."""

from __future__ import annotations

import numpy as np

from skycast.twin.clouds import synthesize_field


def shifted_pair(n: int = 128, d_col: float = 3.0, d_row: float = -2.0, *, seed: int = 3,
                 outer_scale_m: float = 1500.0):
    """A k^-5/3 field and the same field moved by (d_col, d_row) cells (periodic, via FFT)."""
    f = synthesize_field(2 * n, 25.0, outer_scale_m, seed=seed).astype(float)
    ky = np.fft.fftfreq(2 * n)[:, None]
    kx = np.fft.fftfreq(2 * n)[None, :]
    g = np.real(np.fft.ifft2(np.fft.fft2(f) * np.exp(-2j * np.pi * (kx * d_col + ky * d_row))))
    return f[:n, :n].astype(np.float32), g[:n, :n].astype(np.float32)


def make_tiny_twin():
    """A 192 x 192 px equisolid camera under one cumulus layer of known velocity (twin)."""
    from skycast.twin.render import prepare_camera
    from skycast.twin.scene import parse_scene
    from skycast.twin.world import TwinWorld

    scene = parse_scene({
        "id": "motion-test", "site": {"id": "t", "latitude": 32.88, "longitude": -117.23,
                                      "altitude_m": 120},
        "cameras": [{"id": "c", "kind": "usi", "image_size": [192, 192],
                     "projection": "equisolid", "rotation_deg": 10.0}],
        "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4,
                    "texture_scale_m": 4000, "velocity_ms": [7.0, -4.0], "grid_size": 512,
                    "grid_spacing_m": 30, "evolution_timescale_s": 1800, "seed": 4}],
        "seed": 7,
    })
    return scene, TwinWorld(scene), prepare_camera(scene.cameras[0])
