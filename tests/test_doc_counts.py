"""Counts the docs state agree with each other and with what they count (issue 21, item 5).

The bad-input corpus (``tests/flows/bad_input_corpus.py``): README's count, the summary line of
``docs/bad_input.md`` (written by ``python docs/make_bad_input_table.py``) and the number of
cases in the corpus are one number; the table has one row per case.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _corpus_ids() -> list[str]:
    sys.path.insert(0, str(ROOT / "tests" / "flows"))
    try:
        from bad_input_corpus import CASES
    finally:
        sys.path.remove(str(ROOT / "tests" / "flows"))
    return [c.id for c in CASES]


def test_bad_input_counts_agree():
    ids = _corpus_ids()
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"each of the (\d+) bad inputs", readme)
    assert m, "README no longer states the bad-input count"
    table = (ROOT / "docs" / "bad_input.md").read_text()
    s = re.search(r"^(\d+) cases: ", table, re.M)
    assert s, "docs/bad_input.md has no summary line"
    rows = re.findall(r"^\| `([^`]+)` \|", table, re.M)
    assert int(m.group(1)) == int(s.group(1)) == len(ids), (
        f"README {m.group(1)}, docs/bad_input.md {s.group(1)}, corpus {len(ids)}: rerun "
        "python docs/make_bad_input_table.py and update README")
    assert sorted(rows) == sorted(ids)
