"""The verb corpus (``verb_corpus.py``): every verb with one thing broken, against a copy of a
stored archive; each case's exact outcome, and no failed command changing what is stored."""

from __future__ import annotations

from collections import Counter

import pytest
from verb_corpus import VERB_CASES, assert_verb_outcome, make_env, run_verb_case

IDS = [c.id for c in VERB_CASES]
VERBS = {"detect-folder", "detect", "motion-folder", "motion", "stereo", "forecast-folder",
         "forecast", "evaluate-table", "evaluate", "compare", "reprocess", "nightly", "gc",
         "migrate", "characterise", "twin", "info"}


def test_verb_corpus_breadth():
    assert len(IDS) == len(set(IDS)), "case ids must be unique"
    assert {c.verb for c in VERB_CASES} == VERBS
    kinds = Counter(c.expect for c in VERB_CASES)
    assert kinds["usage"] >= 20 and kinds["error"] >= 10 and kinds["partial"] >= 2


@pytest.mark.parametrize("case", VERB_CASES, ids=IDS)
def test_verb_case(case, forecast_twin, tmp_path):
    url, dom, _ = forecast_twin
    env = make_env(url, dom, tmp_path)
    out, changed = run_verb_case(case, env)
    assert_verb_outcome(case, env, out, changed)
