"""Motion methods against known truth: shifted textured fields and the twin's layer velocity.

Tolerances are the acceptance figures of the motion stage: speed within 5 % and direction
within 5 deg of the truth (docs/MOTION.md).
"""

import numpy as np
import pandas as pd
import pytest
from motion_synth import make_tiny_twin, shifted_pair

from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector
from skycast.motion.interface import DEFAULT_METHOD, get_method, method_names
from skycast.motion.ncc import FLAG_SEARCH_EDGE, ncc_vectors
from skycast.motion.qc import level1, vector_azimuth_deg
from skycast.registry import UnknownMethodError

FAST = ["ncc", "dis", "farneback"]


def _errors(u, v, ut, vt):
    speed = abs(np.hypot(u, v) / np.hypot(ut, vt) - 1.0)
    ddir = abs((vector_azimuth_deg(u, v) - vector_azimuth_deg(ut, vt) + 180) % 360 - 180)
    return speed, ddir


def test_ncc_recovers_a_subcell_shift():
    a, b = shifted_pair(128, 3.4, -2.3)
    vec = ncc_vectors(a, b, 30.0, spacing_m=50.0, tile_px=16)
    ok = vec.corr > 0.8
    assert ok.sum() > 20
    assert np.median(vec.d_col[ok]) == pytest.approx(3.4, abs=0.1)
    assert np.median(vec.d_row[ok]) == pytest.approx(-2.3, abs=0.1)
    # (d_col, d_row) cells over 30 s at 50 m: u east, v north in m/s
    assert np.median(vec.u_ms[ok]) == pytest.approx(3.4 * 50 / 30, abs=0.2)


def test_ncc_search_window_is_bounded_by_the_maximum_speed():
    a, b = shifted_pair(128, 9.0, 0.0)
    # 9 cells x 50 m / 30 s = 15 m/s; a 10 m/s bound (window half width 6 cells) cannot find it
    vec = ncc_vectors(a, b, 30.0, spacing_m=50.0, max_speed_ms=10.0)
    assert np.all(np.abs(vec.d_col) <= 6.5)
    assert np.mean((vec.flags & FLAG_SEARCH_EDGE) > 0) > 0.5
    assert level1(vec).n_kept < 0.5 * len(vec)
    vec = ncc_vectors(a, b, 30.0, spacing_m=50.0, max_speed_ms=20.0)
    assert level1(vec).u_ms == pytest.approx(15.0, abs=0.3)


def test_ncc_skips_textureless_and_missing_tiles():
    a, b = shifted_pair(96, 2.0, 1.0)
    a[:, :48] = 1.0  # flat: no texture
    b[:, :48] = 1.0
    a[:48, 48:] = np.nan
    vec = ncc_vectors(a, b, 30.0, spacing_m=50.0)
    assert vec.n_tiles == 36 and 0 < len(vec) <= 9
    assert np.all(vec.col > 48) and np.all(vec.row > 48)


@pytest.mark.parametrize("name", FAST)
def test_methods_on_a_shifted_field(name):
    a, b = shifted_pair(160, 2.6, 1.7, outer_scale_m=800.0)
    est = get_method(name)(a, b, 30.0, spacing_m=40.0)
    ut, vt = 2.6 * 40 / 30, 1.7 * 40 / 30
    speed, ddir = _errors(est.u_ms, est.v_ms, ut, vt)
    assert est.flags == 0 and est.n_vectors > 3
    assert speed < 0.05 and ddir < 5.0
    if name != "ncc":
        assert est.field_ms.shape == (2, 160, 160)


def test_registry_contract():
    assert {"ncc", "dis", "farneback", "pysteps-lucaskanade", "pysteps-vet"} <= set(method_names())
    assert DEFAULT_METHOD in method_names()
    with pytest.raises(UnknownMethodError, match="ncc"):
        get_method("block-matching")


@pytest.fixture(scope="module")
def twin_maps():
    """Radiance red-blue-ratio maps of the tiny twin at the layer height, 30 s apart."""
    from skycast.twin.render import to_image, trace_radiance

    scene, world, view = make_tiny_twin()
    H = scene.layers[0].base_height_m
    proj = CloudMapProjector(view.model, H, CloudMapGrid.covering(H, max_zenith_deg=70, n=160),
                             max_zenith_deg=70.0)
    maps = []
    for t in pd.date_range("2024-05-01T18:00Z", periods=3, freq="30s"):
        tr = trace_radiance(view, world.state(t))
        rgb = to_image(view, tr.rgb)
        maps.append(proj.to_map(rgb[..., 0] / np.maximum(rgb[..., 2], 1e-6)))
    return maps, proj.grid.spacing_m, scene.layers[0].velocity_ms


@pytest.mark.parametrize("name", FAST)
def test_methods_on_the_twin_layer(twin_maps, name):
    """Twin truth: a textured cumulus layer at 1500 m moving at (7, -4) m/s."""
    maps, dx, (ut, vt) = twin_maps
    est = [get_method(name)(maps[i], maps[i + 1], 30.0, spacing_m=dx) for i in range(2)]
    u = np.median([e.u_ms for e in est])
    v = np.median([e.v_ms for e in est])
    speed, ddir = _errors(u, v, ut, vt)
    assert speed < 0.05, (u, v)
    assert ddir < 5.0, (u, v)


def test_unknown_dis_preset_names_the_valid_ones():
    from skycast.errors import BadInputError
    from skycast.motion.flow import dis_flow

    with pytest.raises(BadInputError, match="unknown preset 'slow' .valid: ultrafast, fast, "
                                            "medium"):
        dis_flow(np.zeros((16, 16)), np.zeros((16, 16)), preset="slow")
