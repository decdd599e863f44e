"""The archive summary behind ``skycast info``: one row per image cube, sensor network, product,
calibration and quarantine list."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd


def _gaps(t: np.ndarray) -> int:
    """Number of gaps: intervals longer than 1.5 times the median interval (``t`` sorted)."""
    if t.size < 3:
        return 0
    dt = np.diff(t.astype("int64"))
    med = np.median(dt)
    return int((dt > 1.5 * med).sum()) if med > 0 else 0


def _first_last(t: np.ndarray) -> tuple[Any, Any]:
    return (pd.Timestamp(t[0]), pd.Timestamp(t[-1])) if t.size else (None, None)


class SummaryMixin:
    """:meth:`summary` of :class:`skycast.storage.archive.Archive`."""

    def _dataset_row(self, site: str, kind: str, name: str) -> dict:
        """Summary row of an xarray-written group (product, calibration)."""
        row = {"site": site, "kind": kind, "name": name, "start": None, "end": None,
               "count": None, "gaps": None, "detail": ""}
        try:
            ds = self._open_xr(f"{site}/{kind}/{name}")
        except Exception as exc:  # noqa: BLE001 - a summary never fails on one odd group
            row["detail"] = f"unreadable: {exc}"
            return row
        tdim = next((d for d in ("time", "issue_time") if d in ds.coords), None)
        if tdim is not None and np.issubdtype(ds[tdim].dtype, np.datetime64):
            t = np.sort(ds[tdim].values.astype("datetime64[ns]"))
            row.update(start=_first_last(t)[0], end=_first_last(t)[1], count=int(t.size),
                       gaps=_gaps(t))
        vars_ = sorted(v for v in ds.data_vars if v != "ledger")
        detail = ", ".join(vars_)
        if "ledger" in ds:
            done = int((ds["ledger"].values > 0).sum())
            detail += f"; {done}/{ds['ledger'].size} chunks finished"
        row["detail"] = detail
        return row

    def summary(self) -> list[dict]:
        """One row per image cube, sensor network, product and quarantine list.

        Keys: ``site, kind, name, start, end, count, gaps, detail``. ``count`` is finished
        images / time steps; ``gaps`` counts intervals longer than 1.5 x the median interval.
        """
        rows: list[dict] = []
        for site in self.sites():
            for inst in self.instruments(site):
                t = self._slot_times(site, inst)
                done = self.image_ledger(site, inst).done_mask()[: t.size]
                td = np.sort(t[done])
                h, w, b = self.image_shape(site, inst)
                rows.append({
                    "site": site, "kind": "images", "name": inst,
                    "start": pd.Timestamp(int(td[0])) if td.size else None,
                    "end": pd.Timestamp(int(td[-1])) if td.size else None,
                    "count": int(td.size), "gaps": _gaps(td),
                    "detail": f"{h}x{w}x{b} uint16, {t.size - td.size} unfinished",
                })
            for net in self.networks(site):
                a = self._group(f"{site}/sensors/{net}")
                t = np.sort(np.asarray(a["time"][:], dtype="int64"))
                nst = a["station"].shape[0]
                vars_ = sorted(k for k, arr in a.arrays()
                               if tuple(arr.metadata.dimension_names or ()) == ("obs", "station"))
                rows.append({
                    "site": site, "kind": "sensors", "name": net,
                    "start": pd.Timestamp(int(t[0])) if t.size else None,
                    "end": pd.Timestamp(int(t[-1])) if t.size else None,
                    "count": int(t.size), "gaps": _gaps(t),
                    "detail": f"{nst} stations: {', '.join(vars_)}",
                })
            for name in self.products(site):
                rows.append(self._dataset_row(site, "products", name))
            for name in self._members(site, "calibrations"):
                rows.append(self._dataset_row(site, "calibrations", name))
            q = self.quarantined(site)
            if q:
                rows.append({"site": site, "kind": "quarantine", "name": "", "start": None,
                             "end": None, "count": len(q), "gaps": None,
                             "detail": "; ".join(sorted({r["kind"] for r in q}))})
        return rows
