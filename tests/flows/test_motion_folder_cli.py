"""``skycast motion-folder``: the JSON contract on a tiny synthetic fisheye sequence.

Truth: a k^-5/3 cloud field at 1500 m moving at (12, 6) m/s seen by an ideal equisolid camera,
so the advected mask must beat persistence; an unreadable file, a night frame and a gap are
skipped and counted.
"""

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from skycast.camera.model import CameraModel
from skycast.flows.cli import app
from skycast.geometry.rays import layer_intersection
from skycast.twin.clouds import synthesize_field


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("seq")
    n_px = 200
    f = synthesize_field(512, 25.0, 2500.0, seed=5)
    m = CameraModel.simple(projection="equisolid", image_size=(n_px, n_px),
                           center_xy_px=((n_px - 1) / 2, (n_px - 1) / 2), radius_px=0.47 * n_px)
    zen, az = m.view_directions(n_px, n_px)
    e, nn = layer_intersection((0, 0, 0), zen, az, 1500.0, max_zenith_deg=85.0)
    inside = np.isfinite(zen)
    # a gap after 8 min; long enough for the blend's weights to verify (skycast.motion.blend)
    minutes = [*np.arange(0, 8.5, 0.5), 10, 10.5, 11, 11.5]
    for k, mnt in enumerate(minutes):
        t = 60.0 * mnt
        col = np.nan_to_num((e - 12.0 * t) / 25.0).astype(np.float32)
        row = np.nan_to_num((nn - 6.0 * t) / 25.0).astype(np.float32)
        g = cv2.remap(f, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        c = np.clip((g - 0.3) * 2.0, 0, 1)
        img = np.stack([220 + 25 * c, 140 + 100 * c, 90 + 150 * c], axis=-1)  # BGR
        if k == 6:
            img = img * 0.03  # night
        img[~inside] = 0
        ss = int(t)
        name = f"2024-05-01_18-{ss // 60:02d}-{ss % 60:02d}.jpg"
        cv2.imwrite(str(d / name), img.astype(np.uint8))
    (d / "2024-05-01_18-13-00.jpg").write_bytes(b"not a jpeg")
    (d / "notes.jpg").write_bytes(b"x")  # does not match the pattern
    return d


def test_motion_folder_json_contract(folder):
    r = CliRunner().invoke(app, ["motion-folder", str(folder), "--time-pattern",
                                 "%Y-%m-%d_%H-%M-%S.jpg", "--horizons", "1,2", "--json",
                                 "--workers", "1"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["horizons_min"] == [1.0, 2.0]
    for key in ("advected_agreement", "persistence_agreement", "n_pairs"):
        assert len(out[key]) == 2
    assert 0 < out["mean_cloud_fraction"] < 1
    assert out["n_unreadable"] == 1 and out["n_night"] == 1 and out["n_unmatched_names"] == 1
    assert out["n_gaps"] >= 1
    assert all(n > 0 for n in out["n_pairs"])
    assert "issue image and at the target" in out["scored_on"]
    for key in ("advection_only_agreement", "blend_weight_mean"):
        assert len(out[key]) == 2
    # one layer: (12, 6) m/s at 1500 m is (8, 4) m/s on the 1000 m map (eq. 6.1), 18.4 of its
    # 29.2 m cells a minute; rarely split into two layers
    assert out["median_motion_cells_per_min"] == pytest.approx(18.4, rel=0.15)
    assert 0 <= out["share_pairs_two_layers"] < 0.5
    assert len(out["median_layer_speeds_cells_per_min"]) in (0, 2)
    # the clouds move 720 m a minute: advection beats persistence at both horizons
    for a, p in zip(out["advected_agreement"], out["persistence_agreement"], strict=True):
        assert a > p + 0.03


def test_motion_folder_errors(folder, tmp_path):
    r = CliRunner().invoke(app, ["motion-folder", str(tmp_path), "--time-pattern",
                                 "%Y%m%d.jpg", "--json"])
    assert r.exit_code == 1 and "no JPEG/PNG file name matches" in r.output
    r = CliRunner().invoke(app, ["motion-folder", str(folder), "--time-pattern",
                                 "%Y-%m-%d_%H-%M-%S.jpg", "--method", "nope", "--json"])
    assert r.exit_code == 2 and "valid names" in r.output
    r = CliRunner().invoke(app, ["motion-folder", str(folder), "--time-pattern",
                                 "%Y-%m-%d_%H-%M-%S.jpg", "--horizons", "x"])
    assert r.exit_code == 2
