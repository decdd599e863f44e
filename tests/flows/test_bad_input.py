"""The bad-input corpus (``bad_input_corpus.py``): every case through the command line, each with
its exact outcome (a one-line error naming the file or option and no traceback, or a quarantine
record and the rest of the input stored). ``docs/make_bad_input_table.py`` writes the outcome
table of the same cases to ``docs/bad_input.md``."""

from __future__ import annotations

from collections import Counter

import pytest
from bad_input_corpus import CASES, assert_outcome, run_case

IDS = [c.id for c in CASES]


def test_corpus_breadth():
    assert len(IDS) == len(set(IDS)), "case ids must be unique"
    assert len(CASES) >= 102
    kinds = Counter(c.expect for c in CASES)
    assert kinds["quarantine"] >= 20 and kinds["error"] >= 60 and kinds["usage"] >= 15
    groups = {c.group for c in CASES}
    assert {"images", "brackets", "sensors-csv", "sensors-midc", "sensors-srml",
            "sensors-surfrad", "sensors-arm", "sensors-hdf5", "configs", "tracks", "cli",
            "archive", "siting", "evaluation"} <= groups


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_bad_input_case(case, tmp_path):
    reason = case.skip_reason()
    if reason:
        pytest.skip(reason)
    out = run_case(case, tmp_path)
    assert_outcome(case, out, tmp_path)
