"""The learned classifier: the shipped model's contract, a fresh tiny model on twin truth.

The model files are read by ``skycast.storage.models`` (tests/storage/test_models.py); here
the science package gets the model object or its text.
"""

import numpy as np
import pytest

from skycast.detect.features import FEATURE_NAMES
from skycast.detect.learned import LearnedModel, detect_learned
from skycast.errors import ConfigError
from skycast.storage.models import load_learned_model, read_model, shipped_model_path


def test_shipped_model_sidecar_and_contract():
    import cv2
    import pandas as pd
    from detect_twin import CU, render, scene

    from skycast.detect.evaluate import confusion, scores
    from skycast.twin.tone import TSI_TONE, camera_tone

    m = load_learned_model()
    assert set(m.meta["features"]) <= set(FEATURE_NAMES)
    assert m.booster.feature_name() == list(m.meta["features"])
    assert m.meta["training"]["source"].startswith("synthetic twin")
    assert shipped_model_path().stat().st_size < 5e6  # small package data
    # a twin frame (not a training frame: another year, scene and seed) through the TSI tone
    st, rad, truth, v = render(scene([CU], size=160), [pd.Timestamp("2024-05-02 19:30",
                                                                     tz="UTC")])[0]
    img = np.round(255 * camera_tone(np.nan_to_num(rad), TSI_TONE, valid=v.valid))
    img = img.astype(np.uint8)
    sky = truth != 255
    c = detect_learned(img, sky=sky, model=m)
    assert c.shape == truth.shape and c.dtype == np.uint8
    assert (c[~sky] == 255).all()
    cloud = ((truth == 1) | (truth == 2)).astype(np.uint8)
    edge = cv2.dilate(cloud, np.ones((5, 5), np.uint8)).astype(bool) & (truth == 0)
    s = scores(confusion(truth, c, ~edge))
    # measured 2026-12-15: clear 0.97 kept clear, 64 % of the cloud found, binary 0.68 (the
    # colour-only model is cautious on a sky 92 % cloudy; docs/DETECT.md)
    assert s["confusion"][0][0] > 0.9
    cloud = np.asarray(s["confusion"])[1:, 1:].sum(axis=1) @ np.asarray(
        s["truth_fraction"][1:]) / sum(s["truth_fraction"][1:])
    assert cloud > 0.5
    assert s["binary_accuracy"] > 0.6


def test_model_from_text_checks_version_and_features():
    f = read_model()
    with pytest.raises(ConfigError, match="LightGBM"):
        LearnedModel.from_text(f.text, {**f.meta, "lightgbm_version": "2.3.0"}, source="m.txt")
    with pytest.raises(ConfigError, match="features"):
        LearnedModel.from_text(f.text, {**f.meta, "features": ["no-such-feature"]})
    # text alone: the booster's own feature names
    m = LearnedModel.from_text(f.text)
    assert m.meta["features"] == list(f.meta["features"])
    img = np.full((40, 50, 3), (80, 120, 200), np.uint8)
    a = detect_learned(img, model=f.text, run_px=200)
    b = detect_learned(img, model=load_learned_model(), run_px=200)
    assert a.shape == (40, 50) and (a == b).all()
    with pytest.raises(ConfigError, match="model"):
        detect_learned(img, model=None)


def test_tiny_model_trained_on_twin_beats_chance():
    from skycast.detect.evaluate import confusion, scores
    from skycast.detect.training import train_booster, twin_frames, twin_training_samples

    frames = list(twin_frames(5, seed=4, size_px=96))
    x, y, _ = twin_training_samples(0, frames=frames[:4], pixels_per_frame=1500)
    assert set(np.unique(y)) <= {0, 1, 2} and x.shape[1] == len(FEATURE_NAMES)
    b = train_booster(x, y, rounds=15, params={"num_threads": 1})
    m = LearnedModel(b, {"run_px": 400}, "memory")
    img, truth, _ = frames[4]
    s = scores(confusion(truth, detect_learned(img, sky=truth != 255, model=m)))
    assert s["binary_accuracy"] > 0.7
