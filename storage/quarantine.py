"""Quarantine records of an archive: inputs that were not ingested, with the reason.

``/<site>/quarantine`` holds the records as one JSON text attribute ``records`` (a list of
``{source, reason, kind, recorded}``), written in the transaction of the run that found them.
"""

from __future__ import annotations

import pandas as pd

from skycast.storage.cf import cf_attrs, from_json_text, json_text


class QuarantineMixin:
    """Quarantine methods of :class:`skycast.storage.archive.Archive`."""

    def quarantine(self, site: str, source: str, reason: str, *, kind: str = "image") -> dict:
        """Record an input that was not ingested, with the reason. Repeats are not duplicated.

        Inside a transaction or run the record commits with it.
        """
        self._writable()
        rec = {"source": str(source), "reason": str(reason), "kind": kind,
               "recorded": pd.Timestamp.now("UTC").isoformat()}
        recs = self.quarantined(site)
        if any(r["source"] == rec["source"] and r["reason"] == rec["reason"] for r in recs):
            return rec
        with self._write(f"quarantine {site}: {source}") as root:
            self._ensure_site_id(site)
            g = root.require_group(f"{site}/quarantine")
            g.attrs.update(cf_attrs({"title": f"inputs of {site} that were not ingested",
                                     "records": json_text([*recs, rec])}))
        return rec

    def quarantined(self, site: str) -> list[dict]:
        """Quarantine records of a site (source, reason, kind, recorded)."""
        if not self._has(f"{site}/quarantine"):
            return []
        return list(from_json_text(self._group(f"{site}/quarantine").attrs.get("records"), [])
                    or [])
