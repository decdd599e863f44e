"""Camera calibrations inside the archive, per site and instrument, with a validity start.

Layout (in :class:`skycast.storage.archive.Archive`): ``/<site>/calibrations/<instrument>``, a dataset on
dimension ``valid_from`` whose ``attrs["calibrations"]`` is a JSON list of entries, oldest
validity first::

    {"id": "<site>/<instrument>/<valid_from>", "valid_from": ISO-8601 UTC, "created": ISO UTC,
     "model": CameraModel.to_dict(), "metrics": {...}, "source": "..."}

A calibration is valid from its ``valid_from`` until the next one's. Products record the ``id``
of the calibration they used (:func:`calibration_id`). The same module reads sun-track CSV files
(``time_utc,x_px,y_px``) for ``skycast calibrate-track``.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from skycast.camera.model import CameraModel
from skycast.camera.track import MIN_TRACK_POINTS
from skycast.errors import BadInputError
from skycast.jsonable import clean_json as _jsonable
from skycast.times import iso_z, to_datetime64, to_utc, to_utc_timestamp

__all__ = [
    "read_sun_track",
    "check_sun_track",
    "write_sun_track",
    "store_calibration",
    "list_calibrations",
    "load_calibration",
    "calibration_id",
    "calibration_attrs",
]

def read_sun_track(path: str | Path) -> pd.DataFrame:
    """Read a sun-track CSV with columns ``time_utc,x_px,y_px`` (extra columns are kept).

    Times without a zone are read as UTC (the column name documents it); times with an offset
    are converted to UTC (:func:`skycast.times.to_utc`). Row order is kept. Empty pixel cells
    are NaN (a missing detection; :func:`check_sun_track` decides whether enough are left).

    Raises
    ------
    BadInputError
        Missing or empty file, a folder, not UTF-8, missing column, unparseable time or
        non-numeric pixel values (row named).
    """
    import fsspec


    src = str(path)
    if "://" not in src and Path(src).is_dir():
        raise BadInputError(src, "is a folder, not a sun-track file")
    try:
        with fsspec.open(src, "rt", encoding="utf-8") as fh:
            df = pd.read_csv(fh)
    except FileNotFoundError:
        raise BadInputError(src, "sun-track file not found") from None
    except pd.errors.EmptyDataError:
        raise BadInputError(src, "empty file: expected a header time_utc,x_px,y_px and one row "
                            "per sun position") from None
    except UnicodeDecodeError as exc:
        raise BadInputError(src, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except pd.errors.ParserError as exc:
        raise BadInputError(src, f"not a readable CSV file: {str(exc).strip()[:160]}") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in ("time_utc", "x_px", "y_px") if c not in df.columns]
    if missing:
        raise BadInputError(src, f"missing column(s) {missing}; expected time_utc,x_px,y_px")
    if len(df) == 0:
        raise BadInputError(src, "no rows (a header and no sun positions)")
    text = df["time_utc"].astype(str).str.strip()
    bad = pd.to_datetime(text, errors="coerce", utc=True, format="ISO8601").isna().to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BadInputError(src, f"row {i + 2}, column time_utc: unparseable time "
                            f"{text.iloc[i]!r} (ISO 8601 expected)")
    t = to_utc(text.tolist(), source=f"{src} (column time_utc)", timezone="UTC")
    for col in ("x_px", "y_px"):
        v = pd.to_numeric(df[col], errors="coerce")
        bad = v.isna() & df[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise BadInputError(src, f"row {i + 2}, column {col}: not a number "
                                f"({df[col].iloc[i]!r})")
        df[col] = v.astype(float)
    df["time_utc"] = t
    return df


def check_sun_track(df: pd.DataFrame, source: str, *, min_points: int = MIN_TRACK_POINTS,
                    min_motion_px: float = 1.0) -> pd.DataFrame:
    """Refuse sun tracks no camera model can be fitted to, naming the file.

    A track must hold at least ``min_points`` rows with both pixel coordinates (the fit's own
    minimum, :data:`skycast.camera.track.MIN_TRACK_POINTS`), no time twice
    (one sun position per time), and the sun must move: positions all within
    ``min_motion_px`` of their median are a stuck detection (40 copies of one point would
    otherwise "fit" with an RMSE of 1e-14 px).

    Parameters
    ----------
    df : pandas.DataFrame
        From :func:`read_sun_track`.
    source : str
        The file, named in errors.

    Returns
    -------
    pandas.DataFrame
        ``df`` unchanged (rows with NaN pixels are left for the fit to skip).

    Raises
    ------
    BadInputError
    """
    x = df["x_px"].to_numpy(float)
    y = df["y_px"].to_numpy(float)
    ok = np.isfinite(x) & np.isfinite(y)
    n = int(ok.sum())
    if n == 0:
        raise BadInputError(source, f"no valid sun position: x_px/y_px are empty or NaN in all "
                            f"{len(df)} rows")
    if n < min_points:
        raise BadInputError(source, f"only {n} valid sun positions ({len(df) - n} rows without "
                            f"pixels); need at least {min_points}")
    t = pd.DatetimeIndex(df["time_utc"])[ok]
    dup = t.duplicated()
    if dup.any():
        i = int(np.flatnonzero(ok)[np.flatnonzero(dup)[0]])
        raise BadInputError(source, f"time {t[dup][0].isoformat()} appears twice (row {i + 2} "
                            f"repeats an earlier row; {int(dup.sum())} repeated times): one sun "
                            "position per time")
    r = np.hypot(x[ok] - np.median(x[ok]), y[ok] - np.median(y[ok]))
    if float(r.max()) < min_motion_px:
        raise BadInputError(source, f"the sun does not move: all {n} positions lie within "
                            f"{min_motion_px:g} px of ({np.median(x[ok]):.1f}, "
                            f"{np.median(y[ok]):.1f}); not a sun track")
    return df


def write_sun_track(path: str | Path, times, x_px, y_px) -> None:
    """Write a sun track in the ``time_utc,x_px,y_px`` CSV format (ISO-8601 UTC times)."""
    idx = pd.DatetimeIndex(pd.to_datetime(times))
    if idx.tz is None:
        raise BadInputError(str(path), "sun-track times must be timezone-aware")
    df = pd.DataFrame({"time_utc": to_utc(idx, source=str(path)).strftime("%Y-%m-%dT%H:%M:%SZ"),
                       "x_px": np.asarray(x_px, float), "y_px": np.asarray(y_px, float)})
    df.to_csv(path, index=False)


def calibration_id(site: str, instrument: str, valid_from) -> str:
    """Identifier recorded by products: ``<site>/<instrument>/<valid_from ISO UTC>``."""
    return f"{site}/{instrument}/{iso_z(valid_from, source='valid_from')}"


def _as_archive(archive, mode: str):
    from skycast.storage.archive import Archive

    if isinstance(archive, Archive):
        return archive
    return Archive(str(archive), mode=mode)


def list_calibrations(archive, site: str, instrument: str) -> list[dict[str, Any]]:
    """Stored calibration entries of one instrument (oldest validity first); empty if none.

    ``archive`` is a :class:`skycast.storage.archive.Archive` or its URL.
    """
    arc = _as_archive(archive, "r")
    try:
        ds = arc.calibration(site, instrument)
    except KeyError:
        return []
    return list(json.loads(ds.attrs.get("calibrations", "[]")))


def store_calibration(archive, site: str, instrument: str, model: CameraModel, *,
                      valid_from, metrics: dict[str, Any] | None = None,
                      source: str = "", truth_assisted: list[str] | None = None) -> str:
    """Store (or replace, same validity start) a calibration in the archive; returns its id.

    The calibrations of an instrument live in ``/<site>/calibrations/<instrument>`` as a small
    dataset on dimension ``valid_from`` (RMSE, MAE, STD, number of points, CF attributes) whose
    ``attrs["calibrations"]`` holds every entry as JSON (model parameters included).

    Parameters
    ----------
    archive : Archive or URL (created if absent)
    site, instrument : ids
    model : CameraModel
    valid_from : tz-aware datetime; the calibration holds from then until the next one
    metrics : JSON-safe metrics (rmse_px, mae_px, std_px, n_points, ...)
    source : free text (the sun-track file or time window used)
    truth_assisted : what of it came from the twin's truth (e.g. ``["calibration"]`` for a
        model copied from ``truth_camera``, :mod:`skycast.truth`); stored in the entry, and
        every product mapped with it is truth-assisted
    """
    import xarray as xr

    arc = _as_archive(archive, "a")
    vf = to_utc_timestamp(valid_from, source="valid_from")
    cid = calibration_id(site, instrument, vf)
    entry = {"id": cid, "valid_from": vf.isoformat(),
             "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
             "model": model.to_dict(), "metrics": _jsonable(metrics or {}),
             **({"truth_assisted": sorted(truth_assisted)} if truth_assisted else {}),
             "source": str(source)}
    entries = [e for e in list_calibrations(arc, site, instrument) if e["id"] != cid] + [entry]
    entries.sort(key=lambda e: e["valid_from"])
    t = to_datetime64([e["valid_from"] for e in entries], source="valid_from")
    coords = {"valid_from": ("valid_from", t,
                             {"long_name": "start of validity", "timezone": "UTC"})}
    data = {}
    for key, long in (("rmse_px", "root mean square sun-position error (eq. 3.25a)"),
                      ("mae_px", "mean absolute sun-position error (eq. 3.25b)"),
                      ("std_px", "standard deviation of the sun-position error (eq. 3.25c)")):
        vals = [float(e["metrics"].get(key, np.nan) or np.nan) for e in entries]
        data[key] = ("valid_from", np.asarray(vals), {"units": "pixel", "long_name": long})
    data["n_points"] = ("valid_from", np.asarray(
        [float(e["metrics"].get("n_points", np.nan) or np.nan) for e in entries]),
        {"units": "1", "long_name": "sun positions used in the fit"})
    ds = xr.Dataset(data, coords=coords,
                    attrs={"calibrations": json.dumps(entries, sort_keys=True),
                           "title": f"camera calibrations of {site}/{instrument}"})
    arc.write_calibration(site, instrument, ds, provenance={"calibration_id": cid,
                                                            "source": str(source)})
    return cid


def load_calibration(archive, site: str, instrument: str, at=None
                     ) -> tuple[CameraModel, dict[str, Any]]:
    """The calibration valid at time ``at`` (default: the latest) and its entry.

    Raises
    ------
    BadInputError
        No calibration stored, or none valid at ``at`` (all start later).
    """
    entries = list_calibrations(archive, site, instrument)
    url = getattr(archive, "url", str(archive))
    if not entries:
        raise BadInputError(url, f"no calibration stored for {site}/{instrument}")
    if at is None:
        entry = entries[-1]
    else:
        t = to_utc_timestamp(at, source="valid_from")
        valid = [e for e in entries if pd.Timestamp(e["valid_from"]) <= t]
        if not valid:
            raise BadInputError(url, f"no calibration of {site}/{instrument} valid at "
                                f"{t.isoformat()} (first starts {entries[0]['valid_from']})")
        entry = valid[-1]
    return CameraModel.from_dict(entry["model"]), entry


def calibration_attrs(entry: dict[str, Any]) -> dict[str, str]:
    """Attributes a product stores to record the calibration it used.

    Parameters
    ----------
    entry : dict
        An entry from :func:`load_calibration` or :func:`list_calibrations`.

    Returns
    -------
    dict with ``calibration_id``, ``calibration_valid_from`` and ``camera_model`` (JSON text of
    the model's parameters), all strings so any Zarr / netCDF writer accepts them.
    """
    return {"calibration_id": str(entry["id"]),
            "calibration_valid_from": str(entry["valid_from"]),
            "camera_model": json.dumps(entry["model"], sort_keys=True)}
