"""CF attributes of the archive's groups: one place for the conventions every group states.

Every group carries ``Conventions = "CF-1.10"``; attributes that are dicts (or lists holding
dicts) are stored as JSON strings, so that ``xr.open_zarr(...).to_netcdf(...)`` accepts every
group (netCDF attributes are numbers, strings or flat lists of them).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from skycast.jsonable import clean_json as _clean

__all__ = ["CONVENTIONS", "TIME_ATTRS", "NAT", "cf_attrs", "json_text", "from_json_text"]

CONVENTIONS = "CF-1.10"
NAT = int(np.iinfo("int64").min)
"""int64 fill value of time arrays (NaT)."""

TIME_ATTRS = {
    "units": "nanoseconds since 1970-01-01",
    "calendar": "proleptic_gregorian",
    "standard_name": "time",
    "long_name": "time (UTC)",
    "timezone": "UTC",
    "_FillValue": NAT,
}
"""Attributes of stored int64 time arrays (UTC nanoseconds; xarray decodes them to datetime64)."""


def json_text(obj: Any) -> str:
    """``obj`` as compact, key-sorted JSON text (NaN and infinities as null)."""
    return json.dumps(_clean(obj), sort_keys=True, default=str)


def from_json_text(value: Any, default: Any = None) -> Any:
    """The object stored by :func:`json_text` (values stored as objects are returned as is)."""
    if value is None:
        return default
    if isinstance(value, str):
        try:
            return json.loads(value)
        except ValueError:
            return default
    return value


def _netcdf_ok(v: Any) -> bool:
    if isinstance(v, str | int | float | bool | np.generic):
        return True
    if isinstance(v, list | tuple):
        return all(isinstance(x, str | int | float | np.generic) and not isinstance(x, bool)
                   for x in v) and len({type(x) for x in v}) <= 1
    return False


def cf_attrs(attrs: dict[str, Any], *, conventions: bool = True) -> dict[str, Any]:
    """Group or variable attributes made netCDF-safe, with ``Conventions`` for groups.

    Dicts, lists of dicts, mixed lists and ``None`` become JSON text; booleans become 0/1.
    """
    out: dict[str, Any] = {}
    for k, v in attrs.items():
        if isinstance(v, bool):
            out[k] = int(v)
        elif isinstance(v, list | tuple) and len(v) == 0:
            out[k] = "[]"
        elif _netcdf_ok(v):
            out[k] = list(v) if isinstance(v, tuple) else v
        else:
            out[k] = json_text(v)
    if conventions:
        out["Conventions"] = CONVENTIONS
    return out
