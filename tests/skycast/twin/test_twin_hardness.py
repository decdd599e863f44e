"""The hard motion scene keeps the held-out real day's persistence (issue "real skies" item 1).

``configs/twin/motion-calibrated.yaml`` was set so that its truth masks lose agreement under
persistence like the real day's masks: 0.864 / 0.822 / 0.769 / 0.739 at 1 / 2 / 5 / 10 min
(docs/MOTION.md, "The archive twin's hard scene"). This pins it (a change to the twin's cloud
fields or to the scene that makes it easy again fails here), with bench/twin_hardness.py's
curves on six issue times at 160 px (about 10 s).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))

REAL_DAY = np.array([0.864, 0.822, 0.769, 0.739])  # 1 / 2 / 5 / 10 min, detector masks


@pytest.fixture(scope="module")
def hard():
    from twin_hardness import curves

    return curves("motion-calibrated", size_px=160, step_s=600.0, minutes=50.0)


def test_hard_scene_decays_like_the_real_day(hard):
    pers = np.array(hard["truth_persistence"])
    # within 0.04 of the real day's curve at every horizon (measured 0.859 / 0.807 / 0.761 / 0.743)
    np.testing.assert_allclose(pers, REAL_DAY, atol=0.04)
    assert np.all(np.diff(pers) < 0.005)  # memory is lost, not regained


def test_hard_scene_still_rewards_perfect_vectors(hard):
    gain = np.array(hard["truth_advection"]) - np.array(hard["truth_persistence"])
    # perfect vectors (evolution frozen) gain 0.08-0.14 (measured 0.114 / 0.139 / 0.118 / 0.083):
    # the scene is hard for estimated vectors, not impossible
    assert np.all(gain > 0.05)
    assert np.all(gain < 0.2)


def test_acceptance_scene_is_easier_for_advection():
    from twin_hardness import curves

    easy = curves("motion-cumulus", size_px=96, step_s=600.0, minutes=20.0)
    # the frozen, fast cumulus of the acceptance scene: persistence far below the real day's
    assert easy["truth_persistence"][0] < 0.8
    assert easy["truth_advection"][0] > 0.95
