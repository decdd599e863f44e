"""Camera calibrations inside the archive, per site and instrument, with a validity start.

Layout (Zarr v3, JSON attributes only): group ``calibrations/<site>/<instrument>`` whose
``attrs["calibrations"]`` is a list of entries, oldest validity first::

    {"id": "<site>/<instrument>/<valid_from>", "valid_from": ISO-8601 UTC, "created": ISO UTC,
     "model": CameraModel.to_dict(), "metrics": {...}, "source": "..."}

A calibration is valid from its ``valid_from`` until the next one's. Products record the ``id``
of the calibration they used (:func:`calibration_id`). The same module reads sun-track CSV files
(``time_utc,x_px,y_px``) for ``skycast calibrate-track``.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError

__all__ = [
    "read_sun_track",
    "write_sun_track",
    "store_calibration",
    "list_calibrations",
    "load_calibration",
    "calibration_id",
]

_GROUP = "calibrations"


def read_sun_track(path: str | Path) -> pd.DataFrame:
    """Read a sun-track CSV with columns ``time_utc,x_px,y_px`` (extra columns are kept).

    Times without a zone are read as UTC (the column name says so); times with an offset are
    converted to UTC. Row order is kept.

    Raises
    ------
    BadInputError
        Missing file or column, unparseable time or non-numeric pixel values (row named).
    """
    import fsspec

    try:
        with fsspec.open(str(path), "rt") as fh:
            df = pd.read_csv(fh)
    except FileNotFoundError:
        raise BadInputError(str(path), "sun-track file not found") from None
    except pd.errors.ParserError as exc:
        raise BadInputError(str(path), f"not a readable CSV file: {exc}") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in ("time_utc", "x_px", "y_px") if c not in df.columns]
    if missing:
        raise BadInputError(str(path), f"missing column(s) {missing}; expected time_utc,x_px,y_px")
    if len(df) == 0:
        raise BadInputError(str(path), "no rows")
    try:
        t = pd.to_datetime(df["time_utc"].astype(str).str.strip(), utc=True, format="ISO8601")
    except (ValueError, TypeError) as exc:
        raise BadInputError(str(path), f"column time_utc: unparseable time ({exc})") from None
    for col in ("x_px", "y_px"):
        v = pd.to_numeric(df[col], errors="coerce")
        bad = v.isna() & df[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise BadInputError(str(path), f"row {i + 2}, column {col}: not a number "
                                f"({df[col].iloc[i]!r})")
        df[col] = v.astype(float)
    df["time_utc"] = t
    return df


def write_sun_track(path: str | Path, times, x_px, y_px) -> None:
    """Write a sun track in the ``time_utc,x_px,y_px`` CSV format (ISO-8601 UTC times)."""
    idx = pd.DatetimeIndex(pd.to_datetime(times))
    if idx.tz is None:
        raise BadInputError(str(path), "sun-track times must be timezone-aware")
    df = pd.DataFrame({"time_utc": idx.tz_convert("UTC").strftime("%Y-%m-%dT%H:%M:%SZ"),
                       "x_px": np.asarray(x_px, float), "y_px": np.asarray(y_px, float)})
    df.to_csv(path, index=False)


def _utc(t) -> pd.Timestamp:
    ts = pd.Timestamp(t)
    if ts.tzinfo is None:
        raise BadInputError("valid_from", f"time {t!r} must be timezone-aware (UTC)")
    return ts.tz_convert("UTC")


def calibration_id(site: str, instrument: str, valid_from) -> str:
    """Identifier recorded by products: ``<site>/<instrument>/<valid_from ISO UTC>``."""
    return f"{site}/{instrument}/{_utc(valid_from).strftime('%Y-%m-%dT%H:%M:%SZ')}"


def _open(archive: str | Path, mode: str):
    import zarr

    try:
        return zarr.open_group(str(archive), mode=mode)
    except (FileNotFoundError, zarr.errors.GroupNotFoundError):
        raise BadInputError(str(archive), "archive not found") from None


def _entries(grp) -> list[dict[str, Any]]:
    return list(grp.attrs.get("calibrations", []))


def store_calibration(archive: str | Path, site: str, instrument: str, model: CameraModel, *,
                      valid_from, metrics: dict[str, Any] | None = None,
                      source: str = "") -> str:
    """Store (or replace, same validity start) a calibration; returns its id.

    Parameters
    ----------
    archive : path or URL of the Zarr archive root (created if absent)
    site, instrument : ids
    model : CameraModel
    valid_from : tz-aware datetime; the calibration holds from then until the next one
    metrics : JSON-safe metrics (rmse_px, ...), stored beside the model
    source : free text (e.g. the sun-track file or time window used)
    """
    import zarr

    root = zarr.open_group(str(archive), mode="a")
    grp = root.require_group(f"{_GROUP}/{site}/{instrument}")
    vf = _utc(valid_from)
    cid = calibration_id(site, instrument, vf)
    entry = {"id": cid, "valid_from": vf.isoformat(),
             "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
             "model": model.to_dict(), "metrics": dict(metrics or {}), "source": str(source)}
    entries = [e for e in _entries(grp) if e["id"] != cid] + [entry]
    entries.sort(key=lambda e: e["valid_from"])
    grp.attrs["calibrations"] = entries
    return cid


def list_calibrations(archive: str | Path, site: str, instrument: str) -> list[dict[str, Any]]:
    """Stored calibration entries (oldest validity first); empty if none."""
    root = _open(archive, "r")
    try:
        grp = root[f"{_GROUP}/{site}/{instrument}"]
    except KeyError:
        return []
    return _entries(grp)


def load_calibration(archive: str | Path, site: str, instrument: str, at=None
                     ) -> tuple[CameraModel, dict[str, Any]]:
    """The calibration valid at time ``at`` (default: the latest) and its entry.

    Raises
    ------
    BadInputError
        No calibration stored, or none valid at ``at`` (all start later).
    """
    entries = list_calibrations(archive, site, instrument)
    if not entries:
        raise BadInputError(str(archive), f"no calibration stored for {site}/{instrument}")
    if at is None:
        entry = entries[-1]
    else:
        t = _utc(at)
        valid = [e for e in entries if pd.Timestamp(e["valid_from"]) <= t]
        if not valid:
            raise BadInputError(str(archive), f"no calibration of {site}/{instrument} valid at "
                                f"{t.isoformat()} (first starts {entries[0]['valid_from']})")
        entry = valid[-1]
    return CameraModel.from_dict(entry["model"]), entry
