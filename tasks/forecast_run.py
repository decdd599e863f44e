"""The forecast run in one process: the block options and provenance of a run, its plan, and
:func:`run_forecast_local`, every block of it here (no Prefect, no cluster) with the product
written once. The block and finish functions are :mod:`skycast.tasks.forecast`'s; the Prefect
flow over them is :mod:`skycast.flows.forecast`.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from skycast.tasks.forecast import (
    DEFAULT_BASELINES,
    finish_forecast,
    forecast_block,
    load_sensor_span,
    plan_forecast,
)

__all__ = ["scratch_for", "forecast_kwargs", "forecast_provenance", "plan_forecast_run",
           "run_forecast_local"]


def scratch_for(archive: str) -> str:
    """A scratch folder for block stores: beside a local archive, else the system temp dir."""
    p = Path(archive)
    if "://" not in archive and p.parent.is_dir():
        base = p.parent
    else:
        base = Path(tempfile.gettempdir())
    return tempfile.mkdtemp(prefix=".skycast-forecast-", dir=base)


_BLOCK_KEYS = ("method", "baselines", "classes", "camera", "height", "height_m", "network",
               "horizons_s", "map_px", "step_s", "transposition", "shadow_maps",
               "snapshot_every", "linke_turbidity", "method_options", "steer_lag_s")


def forecast_kwargs(**kw) -> dict:
    """The block options among ``kw`` (None values dropped, so the task defaults apply)."""
    return {k: v for k, v in kw.items() if k in _BLOCK_KEYS and v is not None}


def forecast_provenance(site, instrument, domain, start, end, opts) -> dict:
    return {"site": site, "instrument": instrument, "domain": str(domain), "start": start,
            "end": end, **{k: (list(v) if isinstance(v, tuple) else v) for k, v in opts.items()}}


def plan_forecast_run(archive: str, site: str, instrument: str, start: str | None,
                      end: str | None, opts: dict, *, issue_every_s: float | None = None,
                      block_size: int = 60, shared: dict | None = None) -> list:
    """The blocks of a forecast run (:func:`plan_forecast`); ``opts`` (the block options) get
    the default baselines where none are named."""
    opts.setdefault("baselines", DEFAULT_BASELINES)
    return plan_forecast(archive, site, instrument, start, end,
                         classes=opts.get("classes", "product"), issue_every_s=issue_every_s,
                         block_size=block_size, camera=opts.get("camera", "auto"),
                         shared=shared)


def run_forecast_local(archive: str, site: str, instrument: str, domain: str, *,
                       start: str | None = None, end: str | None = None,
                       issue_every_s: float | None = None, block_size: int = 60,
                       keep_other_issues: bool = False, **options) -> dict:
    """Every block of the forecast in this process (no Prefect, no cluster), then the product
    written once (:func:`finish_forecast`; ``keep_other_issues``: the stored issue times
    outside ``start``..``end`` stay)."""
    opts = forecast_kwargs(**options)
    # read once for all blocks: the image times, the sensor window, the domain, the height,
    # motion and class sources (each block still sees only its own window: forecast_block)
    shared: dict = {}
    blocks = plan_forecast_run(archive, site, instrument, start, end, opts,
                               issue_every_s=issue_every_s, block_size=block_size,
                               shared=shared)
    scratch = scratch_for(archive)
    shared["sensors"] = load_sensor_span(archive, site, blocks, network=opts.get("network"))
    try:
        res = [forecast_block(archive, site, instrument, b, domain=domain, scratch_dir=scratch,
                              shared=shared, in_memory=True, **opts) for b in blocks]
        return finish_forecast(archive, site, instrument, res, provenance=forecast_provenance(
            site, instrument, domain, start, end, opts), keep_other_issues=keep_other_issues)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
