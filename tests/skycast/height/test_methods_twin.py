"""The height methods against the synthetic twin's truth (seed chapter 5; issue acceptance).

Pairs are rendered with the twin's renderer (:mod:`skycast.height.twin_pairs`): two USI-like
cameras with their own tilt, rotation and lens distortion, the true camera models, and the
twin's truth classes as the cloud mask (until a detection stage provides masks). Acceptance for
textured single layers with baseline >= height / 10: median absolute height error <= 3 % and
80th-percentile absolute error <= 10 %. The default suite runs a few pairs; the sweep over
baselines 0.1-2 km, heights 0.5-8 km and four textures is ``slow`` (also ``bench/stereo.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from skycast.errors import BadInputError
from skycast.height.interface import METHODS, get_method
from skycast.height.pair import StereoCamera, fisheye_pixels
from skycast.height.twin_pairs import layer, render_pair, stereo_scene

SIZE = 240  # fisheye image side [px] (about 0.76 deg per pixel at the zenith)


def _errors(res, height_m):
    e = (res.heights_m - height_m) / height_m
    return float(np.median(np.abs(e))), float(np.percentile(np.abs(e), 80)), e.size


@pytest.fixture(scope="module")
def cumulus_pair():
    return render_pair(stereo_scene(1000.0, [layer(1500.0, "cumulus")], size_px=SIZE))


CASES = [  # baseline [m], height [m], texture
    (1000.0, 1500.0, "cumulus"),
    (250.0, 2000.0, "altocumulus"),
    (2000.0, 600.0, "stratocumulus"),
    (500.0, 5000.0, "cirrus"),
]


@pytest.mark.parametrize("baseline,height,texture", CASES)
def test_dp_meets_the_acceptance_on_textured_layers(baseline, height, texture, request):
    if (baseline, height, texture) == CASES[0]:
        f1, f2 = request.getfixturevalue("cumulus_pair")
    else:
        f1, f2 = render_pair(stereo_scene(baseline, [layer(height, texture)], size_px=SIZE))
    res = get_method("dp")(f1.radiance, f2.radiance, f1.camera, f2.camera,
                           cloud1=f1.cloud_class, cloud2=f2.cloud_class)
    med, p80, n = _errors(res, height)
    assert n > 2000, "too few triangulated points"
    assert med <= 0.03 and p80 <= 0.10, f"median {med:.3%}, P80 {p80:.3%}"
    s = res.summary()
    assert s["method"] == "dp" and s["n_points"] == n and s["seconds"] > 0
    assert s["height_p20_m"] <= s["height_p50_m"] <= s["height_p80_m"]
    assert len(res.layers) == 1
    assert np.isfinite(res.height_map_m).sum() == n


def test_sgbm_and_gpm_on_the_same_pair(cumulus_pair):
    f1, f2 = cumulus_pair
    kw = dict(cloud1=f1.cloud_class, cloud2=f2.cloud_class)
    sg = get_method("sgbm")(f1.radiance, f2.radiance, f1.camera, f2.camera, **kw)
    med, p80, n = _errors(sg, 1500.0)
    assert n > 2000 and med <= 0.03 and p80 <= 0.10
    gp = get_method("gpm")(f1.radiance, f2.radiance, f1.camera, f2.camera, **kw)
    assert gp.summary()["height_p50_m"] == pytest.approx(1500.0, rel=0.02)
    # one height for the whole image, found to the 1 m resolution of the binary search
    assert gp.summary()["height_p20_m"] == gp.summary()["height_p80_m"]
    assert gp.info["evaluations"] < len(gp.info["levels_m"]) + 40
    assert set(METHODS.names()) == {"dp", "sgbm", "gpm"}


def test_two_layers_are_separated():
    low = layer(1200.0, "cumulus", lid="low", seed=5) | {"cover_fraction": 0.3}
    high = layer(4500.0, "altocumulus", lid="high", seed=9)
    f1, f2 = render_pair(stereo_scene(800.0, [low, high], size_px=SIZE))
    res = get_method("dp")(f1.radiance, f2.radiance, f1.camera, f2.camera,
                           cloud1=f1.cloud_class, cloud2=f2.cloud_class)
    assert len(res.layers) == 2
    assert res.layers[0].height_m == pytest.approx(1200.0, rel=0.03)
    assert res.layers[1].height_m == pytest.approx(4500.0, rel=0.03)
    assert min(lay.fraction for lay in res.layers) > 0.1
    # per point against the truth base of the cloud each ray meets first: most points right
    x, y = fisheye_pixels(res.rectified.pair, f1.camera.model, res.cols.astype(float),
                          res.rows.astype(float))
    r = np.clip(np.round(y).astype(int), 0, SIZE - 1)
    c = np.clip(np.round(x).astype(int), 0, SIZE - 1)
    truth = f1.cloud_base_m[r, c]
    ok = np.isfinite(truth)
    assert np.median(np.abs(res.heights_m[ok] - truth[ok]) / truth[ok]) < 0.05


def test_cameras_without_common_sky_are_refused(cumulus_pair):
    f1, f2 = cumulus_pair
    far = StereoCamera(f2.camera.model, (30000.0, 0.0, 0.0), "far")
    with pytest.raises(BadInputError, match="no common sky"):
        get_method("dp")(f1.radiance, f2.radiance, f1.camera, far, height_range_m=(300, 3000))


def test_mismatched_image_and_model_are_refused(cumulus_pair):
    f1, f2 = cumulus_pair
    with pytest.raises(BadInputError, match="does not match the camera model"):
        get_method("dp")(f1.radiance[:-10], f2.radiance, f1.camera, f2.camera)


@pytest.mark.slow
@pytest.mark.parametrize("texture", ["cumulus", "altocumulus", "stratocumulus", "cirrus"])
def test_sweep_error_against_base_to_height_ratio(texture):
    """Baselines 0.1-2 km x heights 0.5-8 km: the acceptance where b >= h / 10, and the error
    growing as b / h falls below it (disparities of a few pixels)."""
    rows = []
    for b in (100.0, 500.0, 1000.0, 2000.0):
        for h in (500.0, 1500.0, 4000.0, 8000.0):
            f1, f2 = render_pair(stereo_scene(b, [layer(h, texture)], size_px=300))
            try:
                res = get_method("dp")(f1.radiance, f2.radiance, f1.camera, f2.camera,
                                       cloud1=f1.cloud_class, cloud2=f2.cloud_class)
            except BadInputError:  # no common sky (e.g. 2 km baseline under 500 m cloud)
                continue
            med, p80, n = _errors(res, h)
            rows.append((b / h, med, p80, n))
            if b >= h / 10 and n > 1000:
                assert med <= 0.03 and p80 <= 0.10, (b, h, texture, med, p80)
    ratios = np.array([r[0] for r in rows])
    meds = np.array([r[1] for r in rows])
    assert np.median(meds[ratios < 0.1]) > np.median(meds[ratios >= 0.1])
