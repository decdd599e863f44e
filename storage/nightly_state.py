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
           "release_lock", "record_checkpoint", "checkpoints", "state_path", "content_digest"]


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
    takeover = None
    try:
        # read and write in one transaction: a run that takes the lock between this read and
        # the commit changes the same node, and the commit is refused (icechunk conflict)
        with arc.transaction(f"nightly lock {path}"):
            cur = read_state(arc, site, day)["lock"]
            if cur and cur.get("owner") != owner["owner"]:
                takeover = _stale(cur, stale_s)
                if takeover is None:
                    age = (_now() - pd.Timestamp(cur["heartbeat"])).total_seconds()
                    raise SiteDayLockedError(
                        f"{arc.url}: site {site} day {day} is being processed by another "
                        f"nightly run (owner {cur['owner']}, heartbeat {age:.0f} s ago); wait "
                        f"for it to finish, or the lock is taken over {stale_s:.0f} s after "
                        "its last heartbeat")
            now = _now().isoformat()
            lock = {**owner, "acquired": now, "heartbeat": now}
            arc._wroot.require_group(path).attrs.update({"lock": json.dumps(lock)})
    except SiteDayLockedError:
        raise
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


_VOLATILE = ("written", "recorded", "created", "finished", "acquired", "heartbeat", "seconds")


def _scrub(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _scrub(v) for k, v in sorted(obj.items()) if k not in _VOLATILE}
    if isinstance(obj, list):
        return [_scrub(v) for v in obj]
    if isinstance(obj, str) and obj[:1] in "{[":
        try:
            return _scrub(json.loads(obj))
        except ValueError:
            return obj
    return obj


def content_digest(arc, site: str) -> dict[str, str]:
    """sha256 of every array and group's attributes under ``/<site>`` (path -> digest).

    What two runs must agree on bit for bit: the stored values of every array, and attributes
    and JSON text with the wall-clock fields (``written``, ``recorded``, ``created``,
    ``finished``, ...) removed. Ledger arrays hold finishing times and the ``nightly`` group the
    run's own state: both are left out.
    """
    import hashlib

    import numpy as np
    import zarr

    out: dict[str, str] = {}

    def walk(g: zarr.Group, path: str) -> None:
        out[path + "/.attrs"] = hashlib.sha256(json.dumps(_scrub(dict(g.attrs)), sort_keys=True,
                                                          default=str).encode()).hexdigest()
        for name, a in sorted(g.arrays()):
            if name == "ledger":
                continue
            v = a[...]
            h = hashlib.sha256(str((a.dtype, a.shape)).encode())
            if v.dtype.kind in "OUT":
                h.update(json.dumps([_scrub(x) for x in np.asarray(v).ravel().tolist()],
                                    default=str).encode())
            else:
                h.update(np.ascontiguousarray(v).tobytes())
            h.update(json.dumps(_scrub(dict(a.attrs)), sort_keys=True, default=str).encode())
            out[f"{path}/{name}"] = h.hexdigest()
        for name, sub in sorted(g.groups()):
            if path == site and name == "nightly":
                continue
            walk(sub, f"{path}/{name}")

    walk(arc._group(site), site)
    return out
