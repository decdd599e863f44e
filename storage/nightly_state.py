"""Nightly-run state in the archive: per site-day checkpoints and the site-day lock.

Both live in the attributes of ``/<site>/nightly/<day>`` (one group per site and solar day, so
runs of different site-days never touch the same node):

- ``checkpoints``: JSON text ``{stage: {key, inputs, code_version, config_hash, finished,
  result}}``, one entry per finished stage, each written in its own commit after the stage's
  products were committed. A rerun skips a stage whose stored ``key`` (a hash of the stage,
  site, day, inputs, code version and config hash) equals the one it would run with.
- ``lock``: JSON text ``{owner, host, pid, acquired, heartbeat}`` or empty. Taking it is a commit
  of this node; two runs taking it at once conflict (icechunk's conflict detection on the same
  node) and the second is refused. A lock is stale, and taken over, when its heartbeat is older
  than ``stale_s`` or when its owner ran on this host and that process no longer exists.
"""

from __future__ import annotations

import json
import os
import socket
import uuid
from typing import Any

import pandas as pd

from skycast.errors import SkycastError

__all__ = ["SiteDayLockedError", "new_owner", "read_state", "acquire_lock", "heartbeat",
           "release_lock", "record_checkpoint", "checkpoints", "state_path"]


class SiteDayLockedError(SkycastError):
    """Another nightly run holds the lock of this site-day."""


def state_path(site: str, day: str) -> str:
    """Group path of a site-day's nightly state."""
    return f"{site}/nightly/{day}"


def new_owner() -> dict[str, Any]:
    """An owner record for this process: ``owner`` (host:pid:random), ``host``, ``pid``."""
    host = socket.gethostname()
    pid = os.getpid()
    return {"owner": f"{host}:{pid}:{uuid.uuid4().hex[:8]}", "host": host, "pid": pid}


def _now() -> pd.Timestamp:
    return pd.Timestamp.now("UTC")


def read_state(arc, site: str, day: str) -> dict[str, Any]:
    """``{"checkpoints": {...}, "lock": {...} or None}`` of a site-day as ``arc`` sees it."""
    path = state_path(site, day)
    if not arc._has(path):
        return {"checkpoints": {}, "lock": None}
    attrs = arc._group(path).attrs
    cps = json.loads(attrs.get("checkpoints") or "{}")
    lock = json.loads(attrs.get("lock") or "null")
    return {"checkpoints": cps, "lock": lock}


def checkpoints(arc, site: str, day: str) -> dict[str, dict]:
    """The finished stages of a site-day (stage -> record)."""
    return read_state(arc, site, day)["checkpoints"]


def _alive(lock: dict) -> bool | None:
    """Whether the lock's owner process still runs (None: another host, cannot tell)."""
    if lock.get("host") != socket.gethostname():
        return None
    try:
        os.kill(int(lock["pid"]), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, KeyError, TypeError):
        return True
    return True


def _stale(lock: dict, stale_s: float) -> str | None:
    """Why the lock may be taken over, None while it is held."""
    age = (_now() - pd.Timestamp(lock["heartbeat"])).total_seconds()
    if age > stale_s:
        return f"heartbeat {age:.0f} s old (stale after {stale_s:.0f} s)"
    if _alive(lock) is False:
        return f"owner process {lock.get('pid')} on {lock.get('host')} no longer exists"
    return None


def _write(arc, site: str, day: str, message: str, **attrs: str) -> None:
    with arc.transaction(message):
        g = arc._wroot.require_group(state_path(site, day))
        g.attrs.update(attrs)


def acquire_lock(arc, site: str, day: str, owner: dict, *, stale_s: float = 3600.0) -> str | None:
    """Take the site-day lock in a commit; returns the reason a stale lock was taken over.

    Raises
    ------
    SiteDayLockedError
        Another run holds the lock (its owner and heartbeat age are named), or took it at the
        same moment (the conflicting commit is refused).
    """
    path = state_path(site, day)
    cur = read_state(arc, site, day)["lock"]
    takeover = None
    if cur and cur.get("owner") != owner["owner"]:
        takeover = _stale(cur, stale_s)
        if takeover is None:
            age = (_now() - pd.Timestamp(cur["heartbeat"])).total_seconds()
            raise SiteDayLockedError(
                f"{arc.url}: site {site} day {day} is being processed by another nightly run "
                f"(owner {cur['owner']}, heartbeat {age:.0f} s ago); wait for it to finish, or "
                f"the lock is taken over {stale_s:.0f} s after its last heartbeat")
    now = _now().isoformat()
    lock = {**owner, "acquired": now, "heartbeat": now}
    try:
        _write(arc, site, day, f"nightly lock {path}", lock=json.dumps(lock))
    except SkycastError as exc:
        if "another writer" not in str(exc):
            raise
        raise SiteDayLockedError(f"{arc.url}: site {site} day {day}: another nightly run took "
                                 "its lock at the same moment; this run stops") from None
    return takeover


def _check_owner(arc, site: str, day: str, owner: dict) -> dict:
    state = read_state(arc, site, day)
    lock = state["lock"]
    if not lock or lock.get("owner") != owner["owner"]:
        who = lock.get("owner") if lock else "nobody"
        raise SiteDayLockedError(f"{arc.url}: site {site} day {day}: this run's lock was taken "
                                 f"over (now held by {who}); this run stops")
    return state


def heartbeat(arc, site: str, day: str, owner: dict) -> None:
    """Renew the lock's heartbeat (raises :class:`SiteDayLockedError` if it was taken over)."""
    state = _check_owner(arc, site, day, owner)
    lock = {**state["lock"], "heartbeat": _now().isoformat()}
    _write(arc, site, day, f"nightly heartbeat {state_path(site, day)}", lock=json.dumps(lock))


def record_checkpoint(arc, site: str, day: str, owner: dict, stage: str, record: dict) -> None:
    """Store a finished stage's checkpoint and renew the heartbeat (one commit)."""
    state = _check_owner(arc, site, day, owner)
    cps = {**state["checkpoints"], stage: record}
    lock = {**state["lock"], "heartbeat": _now().isoformat()}
    _write(arc, site, day, f"nightly checkpoint {state_path(site, day)} {stage}",
           checkpoints=json.dumps(cps, sort_keys=True, default=str), lock=json.dumps(lock))


def release_lock(arc, site: str, day: str, owner: dict) -> None:
    """Release the lock if this run still holds it."""
    lock = read_state(arc, site, day)["lock"]
    if lock and lock.get("owner") == owner["owner"]:
        _write(arc, site, day, f"nightly unlock {state_path(site, day)}", lock="")
