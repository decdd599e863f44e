"""Prefect flows of the camera calibration (seed chapter 3).

- :func:`monte_carlo_flow`: the uncertainty experiment of section 3.6.3, chunks of trials in
  parallel over Dask; writes the summary JSON and the figure 3.4 / 3.5 equivalents.
- :func:`calibrate_site_flow`: sun detection in archived images of one instrument over a time
  window (one task per day, in parallel), then one fit that is drift-checked against the stored
  calibration and stored with the window start as its validity start.
"""

from __future__ import annotations

import json
from pathlib import Path

from skycast.flows.runtime import configure_prefect, dask_task_runner

configure_prefect()  # also allows Prefect's temporary server 120 s to start (loaded machines)

from prefect import flow  # noqa: E402

from skycast.tasks.calibrate import (  # noqa: E402
    detect_sun_window,
    fit_and_store,
    image_circle,
    monte_carlo_chunk,
)

__all__ = ["monte_carlo_flow", "run_monte_carlo", "calibrate_site_flow"]


@flow(name="calibration-monte-carlo", log_prints=False)
def monte_carlo_flow(sigmas_px: list[float], n_trials: int = 1000, chunk: int = 50,
                     seed: int = 2014, select: str = "bic", out_dir: str | None = None
                     ) -> list[dict]:
    """Section 3.6.3: ``n_trials`` calibrations at each noise level ``sigmas_px``.

    Returns one summary per sigma (:func:`skycast.camera.uncertainty.summarize`). With
    ``out_dir``, writes ``calib_monte_carlo.json``, ``calib_fig3_4_rmse.png`` and
    ``calib_fig3_5_params.png`` there.
    """
    import numpy as np

    from skycast.camera.uncertainty import plot_curves, seed_case3_truth, summarize

    futures = {}
    for sig in sigmas_px:
        futures[sig] = [monte_carlo_chunk.submit(float(sig), seed, first,
                                                 min(chunk, n_trials - first), select=select)
                        for first in range(0, n_trials, chunk)]
    truth = seed_case3_truth()
    summaries = []
    for sig, futs in futures.items():
        parts = [f.result() for f in futs]
        trials = {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in parts[0]}
        summaries.append(summarize(trials, truth, sig))
    if out_dir:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "calib_monte_carlo.json").write_text(json.dumps(summaries, indent=1))
        if len(summaries) > 1:
            f1, f2 = plot_curves(summaries, truth)
            f1.savefig(out / "calib_fig3_4_rmse.png", dpi=110)
            f2.savefig(out / "calib_fig3_5_params.png", dpi=110)
    return summaries


def run_monte_carlo(sigmas_px: list[float], *, dask_address: str | None = None,
                    n_workers: int | None = None, **kwargs) -> list[dict]:
    """Run :func:`monte_carlo_flow` on a Dask task runner (local cluster by default)."""
    runner = dask_task_runner(dask_address, n_workers=n_workers)
    return monte_carlo_flow.with_options(task_runner=runner)(list(sigmas_px), **kwargs)


@flow(name="calibrate-site", log_prints=False)
def calibrate_site_flow(archive: str, site: str, start: str, end: str,
                        instrument: str | None = None, configs: str | None = None,
                        kind: str = "hdr") -> dict:
    """Detect, fit, drift-check and store the calibration of one instrument.

    Parameters
    ----------
    archive : archive path or URL (images ingested by ``skycast ingest images``)
    site : site id; its config is read from the archive (or ``configs/sites/<site>.yaml``)
    start, end : first and last UTC day (``YYYY-MM-DD``) of the calibration window
    instrument : instrument id (default: the only image cube of the site)
    configs : folder holding ``sites/`` and ``instruments/<id>.yaml`` (default: the packaged
        configs; used when the archive does not hold
        the instrument config stored at ingestion)
    kind : sun detector (``hdr``, ``jpeg`` or ``tsi``)
    """
    import pandas as pd

    from skycast.errors import BadInputError
    from skycast.storage.archive import Archive
    from skycast.storage.configs import default_configs_dir, load_config

    configs = configs or str(default_configs_dir())
    arc = Archive(archive, mode="r")
    if site not in arc.sites():
        raise BadInputError(archive, f"no site {site!r} in the archive (sites: {arc.sites()})")
    insts = arc.instruments(site)
    if instrument is None:
        if len(insts) != 1:
            raise BadInputError(archive, f"site {site!r} has instruments {insts}: pass "
                                "--instrument")
        instrument = insts[0]
    elif instrument not in insts:
        raise BadInputError(archive, f"no images of {site}/{instrument} (have {insts})")
    site_cfg = arc.site_config(site) or load_config(Path(configs) / "sites" / f"{site}.yaml",
                                                    "site")
    inst_cfg = arc.instrument_config(site, instrument) or load_config(
        Path(configs) / "instruments" / f"{instrument}.yaml", "instrument")
    days = pd.date_range(pd.Timestamp(start), pd.Timestamp(end), freq="D")
    if len(days) == 0:
        raise BadInputError("--start/--end", f"empty window {start} .. {end}")
    futs = [detect_sun_window.submit(archive, site, instrument, d.strftime("%Y-%m-%d"),
                                     d.strftime("%Y-%m-%d"), kind=kind) for d in days]
    circle = image_circle.submit(archive, site, instrument, start, end)
    records = [r for f in futs for r in f.result()]
    return fit_and_store(archive, site, instrument, records, projection=inst_cfg.projection,
                         image_size=inst_cfg.image_size, mirrored=inst_cfg.mirrored,
                         latitude=site_cfg.latitude, longitude=site_cfg.longitude,
                         altitude=site_cfg.altitude_m,
                         valid_from=pd.Timestamp(start, tz="UTC").isoformat(),
                         source=f"sun detections {start}..{end}", circle=circle.result())
