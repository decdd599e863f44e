"""Fingerprints of what an archive stores, to prove that a write changed only what it should.

:func:`stored_digests` reads every key of the archive's newest snapshot (group and array
metadata, every chunk) and returns its SHA-256, so two fingerprints taken before and after an
operation tell exactly which keys changed. The fault-injection and SIGKILL tests, and
``skycast migrate`` (which compares every copied value), use it.
"""

from __future__ import annotations

import hashlib
from typing import Any

from zarr.core.buffer import default_buffer_prototype
from zarr.core.sync import sync

__all__ = ["stored_digests", "changed_keys"]


async def _digests(store: Any, prefix: str) -> dict[str, str]:
    proto = default_buffer_prototype()
    out = {}
    async for key in store.list():
        if not key.startswith(prefix):
            continue
        buf = await store.get(key, prototype=proto)
        if buf is not None:
            out[key] = hashlib.sha256(buf.to_bytes()).hexdigest()
    return out


def stored_digests(archive: Any, prefix: str = "") -> dict[str, str]:
    """``{key: sha256}`` of every stored key under ``prefix`` (the archive's current view)."""
    return sync(_digests(archive.store, prefix))


def changed_keys(before: dict[str, str], after: dict[str, str]) -> dict[str, list[str]]:
    """Keys ``removed``, ``changed`` and ``added`` between two :func:`stored_digests`."""
    return {"removed": sorted(set(before) - set(after)),
            "changed": sorted(k for k in before if k in after and before[k] != after[k]),
            "added": sorted(set(after) - set(before))}
