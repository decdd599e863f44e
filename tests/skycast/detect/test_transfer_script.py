"""The held-out choice of docs/detect_transfer.py (docs/DETECT.md, "Across cameras"): tiles
of the tuning images, the choice scored on whole images and tiles, Ashman's D of a
two-Gaussian fit (Ashman, Bird and Zepf 1994, AJ 108, 2348)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from skycast.detect.transfer import FolderRegion, Item

_PATH = Path(__file__).resolve().parents[3] / "docs" / "detect_transfer.py"


@pytest.fixture(scope="module")
def dt():
    spec = importlib.util.spec_from_file_location("detect_transfer", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tiles_keep_only_sky_tiles_of_each_image(dt):
    h = w = 90
    img = np.zeros((h, w, 3), np.uint8)
    truth = np.zeros((h, w), np.uint8)
    yy, xx = np.mgrid[:h, :w]
    sky = (yy - 45) ** 2 + (xx - 45) ** 2 <= 44 ** 2     # a fisheye circle
    it = Item("t", "a", img, truth, "g")
    reg = FolderRegion(sky, np.zeros_like(sky), "fisheye")
    lam = np.zeros((h, w), np.float32)
    items, regs, lams, bris = dt.tiles([it], [reg], [lam], [lam])
    # corners of a circle are not 90 % sky: the middle tile and the four edge tiles are
    assert [x.name for x in items] == ["a:t01", "a:t10", "a:t11", "a:t12", "a:t21"]
    assert all(x.image.shape == (30, 30, 3) and r.sky.shape == (30, 30)
               for x, r in zip(items, regs, strict=True))
    assert len(lams) == len(bris) == 5


def test_choice_counts_whole_images_and_tiles(dt):
    grid = ["split", "keep"]
    # the whole images prefer splitting, their tiles keeping whole: the mean decides
    scores = {"a": [0.90, 0.88], "a:tiles": [0.70, 0.88], "b": [0.80, 0.79]}
    assert dt.choose(scores, ["a", "b"], grid)[0] == "keep"
    whole = {k: v for k, v in scores.items() if not k.endswith(":tiles")}
    assert dt.choose(whole, ["a", "b"], grid)[0] == "split"


def test_ashman_d_tells_two_modes_from_one(dt):
    rng = np.random.default_rng(3)
    one = rng.normal(0.2, 0.05, 20000)
    two = np.concatenate([rng.normal(0.0, 0.03, 10000), rng.normal(0.3, 0.03, 10000)])
    assert dt.gmm2_ashman_d(one, 0.2) < 2.0
    assert dt.gmm2_ashman_d(two, 0.15) > 6.0
