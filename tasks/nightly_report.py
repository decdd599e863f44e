"""The nightly run's report stage (:mod:`skycast.tasks.nightly_stages`): the site-day's Markdown
report, one line per stage, then each stage's answer, its truth-assisted sections titled so."""

from __future__ import annotations

import json
from typing import Any

from skycast.tasks.nightly_context import StageContext

__all__ = ["stage_report", "report_markdown"]

def stage_report(ctx: StageContext) -> dict:
    return {"markdown": report_markdown(ctx.site.id, ctx.day, ctx.results)}


def report_markdown(site: str, day: str, results: dict[str, dict]) -> str:
    """The site-day report: one line per stage with its status, then each stage's details."""
    lines = [f"# skycast nightly: {site}, solar day {day}", "", "| stage | status | seconds |",
             "| --- | --- | --- |"]
    for stage, r in results.items():
        if stage == "report":
            continue
        lines.append(f"| {stage} | {r.get('status')} | {r.get('seconds', '')} |")
    for stage, r in results.items():
        if stage == "report" or not r.get("result"):
            continue
        assisted = _assisted_in(r["result"])
        lines += ["", f"## {stage}" + (" (TRUTH-ASSISTED)" if assisted else ""), ""]
        if assisted:
            from skycast.truth import truth_sentence

            lines += [f"truth_assisted: {assisted}. {truth_sentence(assisted)}", ""]
        lines += ["```json",
                  json.dumps(r["result"], indent=1, sort_keys=True, default=str), "```"]
    return "\n".join(lines) + "\n"


def _assisted_in(result: Any) -> list[str]:
    """The ``truth_assisted`` keys anywhere in a stage's JSON result, sorted."""
    found: set[str] = set()
    if isinstance(result, dict):
        for k, v in result.items():
            if k == "truth_assisted" and isinstance(v, list):
                found |= {str(x) for x in v}
            else:
                found |= set(_assisted_in(v))
    elif isinstance(result, list):
        for v in result:
            found |= set(_assisted_in(v))
    return sorted(found)
