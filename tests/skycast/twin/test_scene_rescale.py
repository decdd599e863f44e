"""skycast.twin.scene.rescale_cameras: a scene's cameras at another image size, their pixel
geometry (principal point, zenith-circle radius) scaled with them."""

from __future__ import annotations

import pytest

from skycast.twin.scene import parse_scene, rescale_cameras


def _scene():
    return {"id": "s", "site": {"id": "x", "latitude": 32.88, "longitude": -117.23,
                                "altitude_m": 100.0},
            "cameras": [{"id": "a", "image_size": [320, 320], "center_xy_px": [160.8, 158.7],
                         "radius_px": 150.0},
                        {"id": "b", "kind": "tsi", "image_size": [640, 480]},
                        {"id": "c", "image_size": [64, 48]}]}


def test_every_camera_scaled_to_the_longest_side_with_its_geometry():
    sc = rescale_cameras(_scene(), 1000)
    a, b, c = sc["cameras"]
    assert a["image_size"] == [1000, 1000]
    assert a["center_xy_px"] == pytest.approx([160.8 * 3.125, 158.7 * 3.125], abs=1e-9)
    assert a["radius_px"] == pytest.approx(468.75, abs=1e-9)  # 150 px x 1000 / 320
    assert b["image_size"] == [1000, 750] and "center_xy_px" not in b
    assert c["image_size"] == [1000, 750]
    cams = {cam.id: cam for cam in parse_scene(sc).cameras}
    assert cams["a"].horizon_radius_px == pytest.approx(468.75)
    assert cams["b"].principal_point == pytest.approx((499.5, 374.5))  # derived, not stored


def test_enlarge_false_only_reduces():
    sc = rescale_cameras(_scene(), 320, enlarge=False)
    a, b, c = sc["cameras"]
    assert a["image_size"] == [320, 320] and a["radius_px"] == 150.0
    assert b["image_size"] == [320, 240]
    assert c["image_size"] == [64, 48]  # already smaller: kept
