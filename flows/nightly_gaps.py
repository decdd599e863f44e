"""What a nightly run (or ``reprocess``) could not produce: its gaps, per stage, camera and day.

A stage records what it skipped inside its result (``{"status": "skipped", "reason": ...}`` per
instrument or pair; an ingest source whose day folder is missing records ``missing_folder``; a
stage whose module is not installed is ``not available``). :func:`site_day_gaps` collects them
from the site-day results into one list of ``{stage, site, day, instrument, reason}``; a run with
any gap is *partial*: it publishes no version (``current`` keeps the last complete one), its
result lists the gaps under ``partial`` and the command exits 3 (README, "Exit codes").

A stage the configuration does not set up (no forecast domain, no stereo pair: reasons ``no ...
configured``) was not asked for, and is no gap; nor is what an instrument cannot have by its
kind (``not applicable``: a shadowband camera's sun calibration, its sun never in view).
"""

from __future__ import annotations

import re
from typing import Any

__all__ = ["site_day_gaps"]

_NOT_ASKED = re.compile(r"^no .* configured")


def _walk(obj: Any, path: list[str]):
    if isinstance(obj, dict):
        status = obj.get("status")
        if status in ("skipped", "not available", "failed"):
            yield path, str(obj.get("reason") or obj.get("error") or status)
            return
        if obj.get("missing_folder"):
            yield path, f"image folder {obj['missing_folder']} does not exist"
        if obj.get("files") == 0 and "times" not in obj:
            yield path, "no sensor files for the day"
        for k, v in obj.items():
            if isinstance(v, dict | list):
                yield from _walk(v, [*path, str(k)])
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk(v, path)


def site_day_gaps(results: list[dict]) -> list[dict]:
    """The gaps of ``run_site_day`` results (module docstring), in run order."""
    out = []
    for r in results:
        for stage, rec in (r.get("stages") or {}).items():
            if not isinstance(rec, dict):
                continue
            top = rec.get("status")
            if top in ("skipped", "not available"):
                reason = str(rec.get("reason") or top)
                if not _NOT_ASKED.match(reason):
                    out.append({"stage": stage, "site": r["site"], "day": r["day"],
                                "reason": reason})
                continue
            for path, reason in _walk(rec.get("result"), []):
                if _NOT_ASKED.match(reason):
                    continue
                g = {"stage": stage, "site": r["site"], "day": r["day"]}
                if path:
                    g["instrument"] = "/".join(path)
                out.append({**g, "reason": reason})
    return out
