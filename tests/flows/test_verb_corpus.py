"""The verb corpus (``verb_corpus.py``): every verb with one thing broken, against a copy of a
stored archive; each case's exact outcome, and no failed command changing what is stored."""

from __future__ import annotations

from collections import Counter

import pytest
from verb_corpus import CORE, VERB_CASES, assert_verb_outcome, make_env, run_verb_case

IDS = [c.id for c in VERB_CASES]
VERBS = {"detect-folder", "detect", "motion-folder", "motion", "stereo", "forecast-folder",
         "forecast", "evaluate-table", "evaluate", "compare", "reprocess", "nightly", "gc",
         "migrate", "characterise", "twin", "info", "calibrate-track", "calibrate",
         "calibrate-uncertainty", "detect-train", "demo", "siting", "version", "examples",
         "ingest"}


def _listed_verbs() -> set[str]:
    """Every verb ``skycast --help`` lists (sub-verbs count under their group)."""
    from skycast.flows.cli import app

    return {c.name or c.callback.__name__ for c in app.registered_commands} | \
        {g.name for g in app.registered_groups}


def test_verb_corpus_breadth():
    assert len(IDS) == len(set(IDS)), "case ids must be unique"
    assert {c.verb for c in VERB_CASES} == VERBS
    listed = _listed_verbs()
    assert listed <= VERBS | {"stereo-days"}, f"verbs without a case: {listed - VERBS}"
    kinds = Counter(c.expect for c in VERB_CASES)
    assert kinds["usage"] >= 60 and kinds["error"] >= 40 and kinds["partial"] >= 2
    per_verb = Counter(c.verb for c in VERB_CASES)
    assert min(per_verb.values()) >= 1, per_verb


def test_archive_doc_states_the_corpus_size():
    """docs/ARCHIVE.md quotes the summary line of ``python tests/flows/verb_corpus.py``: its
    case and verb counts are the corpus's."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "ARCHIVE.md").read_text()
    import re

    m = re.search(r"(\d+) cases over (\d+) verbs: (\d+) of (\d+) as stated", doc)
    assert m, "docs/ARCHIVE.md no longer quotes the verb corpus summary"
    assert int(m.group(1)) == len(VERB_CASES) == int(m.group(4)), \
        "rerun python tests/flows/verb_corpus.py and update docs/ARCHIVE.md"
    assert int(m.group(2)) == len(VERBS)


def test_nightly_serve_reads_the_config_in_one_line(tmp_path, monkeypatch):
    """With a server, ``nightly serve`` of a config whose cron is unparseable: exit 1, one line
    naming the file and the field (no traceback), before any deployment is made."""
    import yaml
    from typer.testing import CliRunner

    import skycast.flows.cli_nightly as cn
    from skycast.flows.cli import app

    monkeypatch.setattr(cn, "_require_server", lambda: None)
    cfg = tmp_path / "nightly.yaml"
    cfg.write_text(yaml.safe_dump({"sites": [{"id": "tiny"}], "stages": ["report"],
                                   "schedule": {"cron": "61 3 * * *"}}))
    res = CliRunner().invoke(app, ["nightly", "serve", "--archive", str(tmp_path / "a.zarr"),
                                   "--config", str(cfg)])
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert res.exit_code == 1 and len(errors) == 1, res.output
    assert "nightly.yaml" in errors[0] and "'61' is not a valid minute" in errors[0]
    assert "Traceback" not in res.output and not (tmp_path / "a.zarr").exists()


def _params() -> list:
    """Every case; the default suite runs the core cases and the first case of every other
    verb, the slow suite (``pytest -m slow tests/flows/test_verb_corpus.py``) the rest."""
    seen = {c.verb for c in VERB_CASES[:CORE]}
    out = []
    for k, c in enumerate(VERB_CASES):
        default = k < CORE or c.verb not in seen
        seen.add(c.verb)
        out.append(pytest.param(c, id=c.id, marks=() if default else pytest.mark.slow))
    return out


@pytest.mark.parametrize("case", _params())
def test_verb_case(case, forecast_twin, tmp_path):
    url, dom, _ = forecast_twin
    env = make_env(url, dom, tmp_path, forecast=case.forecast)
    out, changed = run_verb_case(case, env)
    assert_verb_outcome(case, env, out, changed)
