"""What the demo report's sections read: the archive and the stages' results, real or twin.

:class:`DemoContext` opens the archive once and reads its summary once; the helpers below tell
the real recorded data from the synthetic twin's and say so in the sections' text.
:mod:`skycast.tasks.demo_report` re-exports :class:`DemoContext`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["DemoContext"]


@dataclass
class DemoContext:
    """What every demo section may read: the archive, the stages' results and options."""

    archive: str
    stages: dict[str, dict]
    seconds: float
    series_windows: dict[tuple[str, str], tuple[str, str]] = field(default_factory=dict)
    sections: dict[str, dict] = field(default_factory=dict)
    """Report content of the science stages: stage name -> {title, text, tables, figures}."""
    _arc: object = field(default=None, init=False, repr=False)
    _summary: list[dict] | None = field(default=None, init=False, repr=False)

    @property
    def arc(self):
        """The archive, opened read-only once."""
        if self._arc is None:
            from skycast.storage.archive import Archive

            self._arc = Archive(self.archive, "r")
        return self._arc

    @property
    def summary(self) -> list[dict]:
        """``Archive.summary()``, read once."""
        if self._summary is None:
            self._summary = self.arc.summary()
        return self._summary


def _real_and_twin(ctx: DemoContext) -> tuple[list[dict], list[dict]]:
    """Archive rows of the real recorded data (ingested by ``images/<inst>`` and
    ``sensors/<site>/<network>`` stages) and of the rest (the twin)."""
    real_inst = {k.split("/", 1)[1] for k in ctx.stages if k.startswith("images/")}
    real_sens = {tuple(k.split("/")[1:3]) for k in ctx.stages if k.startswith("sensors/")}
    real, twin = [], []
    for r in ctx.summary:
        is_real = ((r["kind"] == "images" and r["name"] in real_inst)
                   or (r["kind"] == "sensors" and (r["site"], r["name"]) in real_sens))
        (real if is_real else twin).append(r)
    return real, twin


def _real_ids(ctx: DemoContext) -> set[tuple[str, str, str]]:
    real, _ = _real_and_twin(ctx)
    return {(r["site"], r["kind"], r["name"]) for r in real}


def _origin(row: dict, real: set) -> str:
    return ("real recorded data" if (row["site"], row["kind"], row["name"]) in real
            else "synthetic twin")


def _no_real_text(ctx: DemoContext, kind: str, what: str) -> str:
    """A plain sentence when no real recorded data of ``kind`` was ingested, else ""."""
    real, _ = _real_and_twin(ctx)
    if any(r["kind"] == kind for r in real):
        return ""
    return (f" No real recorded {what} were found (no `--data` folder, and no "
            "`../shared/data` beside the working folder): everything shown here is of the "
            "synthetic twin.")
