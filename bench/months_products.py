"""What the months bench (``bench/months.py``) reads back from a run: every product array and
attribute of the site as digests (``skycast.storage.nightly_state.content_digest``) and their
comparison, each site-day's stage seconds and checkpoints, and the merged comparison's
intervals (``intervals.csv``) as a table and compared.
"""

from __future__ import annotations

import contextlib
import os
import threading

import pandas as pd

SITE = "twin-plant"  # the site of configs/nightly/twin-months.yaml


@contextlib.contextmanager
def _environ(env: dict):
    """``os.environ`` updated with ``env`` inside the block (the S3 settings of a run)."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def day_seconds(archive: str, days: list[str], env: dict) -> dict:
    """Per site-day: the sum of its stage seconds from the checkpoints (median, min, max)."""
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    with _environ(env):
        arc = Archive(archive, "r")
        per = []
        for d in days:
            cp = state.checkpoints(arc, SITE, d)
            per.append(sum(float(v.get("seconds") or 0.0) for v in cp.values()))
    s = pd.Series(per)
    return {"median": round(float(s.median()), 1), "min": round(float(s.min()), 1),
            "max": round(float(s.max()), 1), "sum": round(float(s.sum()), 1)}


def digest(archive: str, env: dict) -> dict[str, str]:
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    with _environ(env):
        return state.content_digest(Archive(archive, "r"), SITE)


def _watch_for_checkpoint(archive: str, day: str, env: dict, stage: str,
                          event: threading.Event, stop: threading.Event) -> None:
    """Set ``event`` once ``day`` has checkpointed ``stage`` in ``archive``."""
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    with _environ(env):
        while not stop.is_set():
            with contextlib.suppress(Exception):  # the archive may not exist yet
                arc = Archive(archive, "r")
                if arc._has(state.state_path(SITE, day)) and \
                        state.checkpoints(arc, SITE, day).get(stage):
                    event.set()
                    return
            stop.wait(0.5)


def interval_table(iv: pd.DataFrame) -> dict:
    """Skill and Pearson correlation per horizon: estimate [lo, hi] and n, per forecast."""
    out: dict = {}
    for (metric, fc), g in iv.groupby(["metric", "forecast"], sort=False):
        out.setdefault(metric, {})[fc] = {
            str(int(r.horizon_s)): [None if pd.isna(r.estimate) else round(float(r.estimate), 3),
                                    None if pd.isna(r.lo) else round(float(r.lo), 3),
                                    None if pd.isna(r.hi) else round(float(r.hi), 3), int(r.n)]
            for r in g.itertuples() if r.horizon_s > 0}
    return out


def same_intervals(a: dict, b: dict) -> bool | None:
    if "intervals_csv" not in a or "intervals_csv" not in b:
        return None
    return pd.read_csv(a["intervals_csv"]).equals(pd.read_csv(b["intervals_csv"]))


def equal_products(a: dict[str, str], b: dict[str, str]) -> dict:
    diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return {"paths": len(a), "equal": len(a) - len([k for k in diff if k in a]),
            "different": diff[:20], "n_different": len(diff)}

