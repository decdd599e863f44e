"""Instrument references in the archive, versioned by validity start (as calibrations are).

A reference is what a characterisation (seed section 2.5) measured for one instrument: the dark
model a_ij(t), the flat (relative gain) map, the linear window, the photon-transfer figures,
the stray-light maps, the colour-correction matrix. Each kind lives in the product
``/<site>/products/references/<instrument>/<kind>``: a dataset whose variables carry a leading
``valid_from`` dimension (one slice per version, oldest first) and whose ``attrs["references"]``
is a JSON list of entries::

    {"id": "<site>/<instrument>/<kind>/<valid_from>", "valid_from": ISO-8601 UTC,
     "created": ISO UTC, "metrics": {...}, "source": "..."}

A version holds from its ``valid_from`` until the next one's; storing a version with the same
validity start replaces it. Only :class:`~skycast.storage.archive.Archive`'s public
``write_product`` / ``product`` are used.
"""

from __future__ import annotations

import datetime as dt
import json
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.jsonable import clean_json as _jsonable
from skycast.times import iso_z, to_datetime64, to_utc_timestamp

__all__ = ["REFERENCE_KINDS", "reference_name", "reference_id", "store_reference",
           "list_references", "load_reference"]

REFERENCE_KINDS = ("dark", "flat", "linearity", "ptc", "hdr_noise", "stray_light", "colour")


def reference_name(instrument: str, kind: str) -> str:
    """Product name of a reference kind: ``references/<instrument>/<kind>``."""
    if kind not in REFERENCE_KINDS:
        raise BadInputError("reference", f"unknown reference kind {kind!r}; known: "
                            f"{', '.join(REFERENCE_KINDS)}")
    return f"references/{instrument}/{kind}"


def reference_id(site: str, instrument: str, kind: str, valid_from) -> str:
    """``<site>/<instrument>/<kind>/<valid_from ISO UTC>``, recorded by products that use it."""
    return f"{site}/{instrument}/{kind}/{iso_z(valid_from, source='valid_from')}"


def _as_archive(archive, mode: str):
    from skycast.storage.archive import Archive

    return archive if isinstance(archive, Archive) else Archive(str(archive), mode=mode)


def _stored(arc, site: str, name: str) -> xr.Dataset | None:
    try:
        return arc.product(site, name)
    except KeyError:
        return None


def list_references(archive, site: str, instrument: str, kind: str) -> list[dict[str, Any]]:
    """Stored entries of one reference kind, oldest validity first; empty if none."""
    arc = _as_archive(archive, "r")
    ds = _stored(arc, site, reference_name(instrument, kind))
    if ds is None:
        return []
    return list(json.loads(ds.attrs.get("references", "[]")))


def store_reference(archive, site: str, instrument: str, kind: str,
                    data: dict[str, tuple], *, valid_from, metrics: dict | None = None,
                    source: str = "", attrs: dict | None = None) -> str:
    """Store (or replace, same validity start) one version of a reference; returns its id.

    Parameters
    ----------
    archive : Archive or URL (created if absent)
    site, instrument : ids
    kind : one of :data:`REFERENCE_KINDS`
    data : ``{variable: (dims, array, attrs)}`` of this version (no ``valid_from`` dimension;
        dims such as ``("y", "x")``); every version of a kind must have the same variables
        and shapes
    valid_from : tz-aware start of validity
    metrics : JSON-safe figures of this version (stored in the entry)
    source : free text (the folders measured)
    attrs : dataset attributes (units, method notes)

    Raises
    ------
    BadInputError
        Unknown kind, naive time, or a version whose variables differ from the stored ones.
    """
    arc = _as_archive(archive, "a")
    name = reference_name(instrument, kind)
    vf = to_utc_timestamp(valid_from, source="valid_from")
    rid = reference_id(site, instrument, kind, vf)
    entry = {"id": rid, "valid_from": vf.isoformat(),
             "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
             "metrics": _jsonable(metrics or {}), "source": str(source)}
    variables = {}
    for k, spec in data.items():
        dims, arr = spec[0], spec[1]
        variables[k] = (("valid_from", *dims), np.asarray(arr)[None],
                        dict(spec[2]) if len(spec) > 2 else {})
    new = xr.Dataset(variables)
    t_new = to_datetime64(vf, source="valid_from")[0]
    new = new.assign_coords(valid_from=("valid_from", [t_new]))
    old = _stored(arc, site, name)
    entries = [entry]
    if old is not None:
        old_entries = [e for e in json.loads(old.attrs.get("references", "[]")) if e["id"] != rid]
        if set(old.data_vars) != set(new.data_vars):
            raise BadInputError(rid, f"variables {sorted(new.data_vars)} differ from the stored "
                                f"versions' {sorted(old.data_vars)}")
        # the other versions (none when this one replaces the only stored version)
        keep = old.sel(valid_from=to_datetime64([e["valid_from"] for e in old_entries],
                                                source="valid_from"))
        keep = keep.load()
        keep.attrs = {}
        for v in new.data_vars:
            if keep[v].shape[1:] != new[v].shape[1:]:
                raise BadInputError(rid, f"{v} has shape {new[v].shape[1:]} but the stored "
                                    f"versions have {keep[v].shape[1:]}")
        entries = old_entries + [entry]
        if keep.sizes.get("valid_from", 0):
            new = xr.concat([keep, new], dim="valid_from")
    entries.sort(key=lambda e: e["valid_from"])
    new = new.sortby("valid_from")
    new["valid_from"].attrs.update({"long_name": "start of validity", "timezone": "UTC"})
    new.attrs = {**(attrs or {}), "references": json.dumps(entries, sort_keys=True),
                 "title": f"{kind} reference of {site}/{instrument}", "kind": kind}
    arc.write_product(site, name, new, provenance={"reference_id": rid, "source": str(source)})
    return rid


def load_reference(archive, site: str, instrument: str, kind: str, at=None
                   ) -> tuple[xr.Dataset, dict[str, Any]]:
    """The version valid at ``at`` (default: the latest) as an in-memory dataset without the
    ``valid_from`` dimension, and its entry.

    Raises
    ------
    BadInputError
        None stored, or none valid at ``at`` (all start later).
    """
    arc = _as_archive(archive, "r")
    name = reference_name(instrument, kind)
    ds = _stored(arc, site, name)
    url = getattr(arc, "url", str(archive))
    if ds is None:
        raise BadInputError(url, f"no {kind} reference stored for {site}/{instrument} "
                            "(run skycast characterise with --archive)")
    entries = json.loads(ds.attrs.get("references", "[]"))
    if at is None:
        entry = entries[-1]
    else:
        t = to_utc_timestamp(at, source="valid_from")
        valid = [e for e in entries if pd.Timestamp(e["valid_from"]) <= t]
        if not valid:
            raise BadInputError(url, f"no {kind} reference of {site}/{instrument} valid at "
                                f"{t.isoformat()} (the first starts {entries[0]['valid_from']})")
        entry = valid[-1]
    tv = to_datetime64(entry["valid_from"], source="valid_from")[0]
    one = ds.sel(valid_from=tv).load()
    one.attrs = {k: v for k, v in ds.attrs.items() if k != "references"}
    return one, entry
