"""The characterisation of a twin camera's lab for the demo and the ingest comparison.

:func:`compare_ingest` ingests a twin lab's sky captures without and with the references a
characterisation produced and compares both with the true radiance; :func:`demo_characterisation`
writes a small lab, characterises it (:mod:`skycast.tasks.characterise`), stores the references
and returns the figures and a report section.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from skycast.errors import BadInputError
from skycast.tasks.characterise import (
    CharacterisationRun,
    LabOptions,
    characterise_lab,
    finish_run,
    store_references,
    updated_instrument,
)
from skycast.times import to_naive_utc_timestamp, to_utc_timestamp

__all__ = ["compare_ingest", "demo_characterisation", "DEMO_REDUCTION"]


def compare_ingest(lab_dir: str | Path, run: CharacterisationRun, archive_without: str,
                   archive_with: str, *, erode_px: int = 4) -> dict:
    """Ingest a twin lab's ``sky/`` captures with no references and with the run's, and
    compare both with the true radiance (``truth/sky_radiance/*.npy``).

    The references are stored in ``archive_with`` valid from a day before the first capture,
    and the instrument config names them (``archive:dark``, ``archive:flat``) with the
    measured linear window and colour-correction matrix.

    Returns
    -------
    dict: ``without`` and ``with``, each the mean over captures of
    :func:`skycast.characterise.compare.radiometric_error` figures over the image circle and,
    under ``smooth``, over the pixels away from cloud edges (where demosaicing, not the
    references, sets the error), plus per capture.
    """
    import pandas as pd

    from skycast.characterise.compare import radiometric_error, smooth_mask
    from skycast.storage.archive import Archive
    from skycast.storage.configs import load_config
    from skycast.storage.images import discover
    from skycast.tasks.ingest import ingest_capture, plan_images, record_results

    root = Path(lab_dir)
    site = load_config(root / "site.yaml", "site")
    inst0 = load_config(root / "instrument.yaml", "instrument")
    caps = discover(str(root / "sky"), inst0, site).captures
    if not caps:
        raise BadInputError(str(root / "sky"), "no sky captures to ingest")
    first = min(c.time for c in caps)
    store_references(run, archive_with, site.id, inst0.id, first - pd.Timedelta(days=1))
    inst1 = updated_instrument(inst0, run, dark_reference="archive:dark",
                               flat_reference="archive:flat")
    out: dict = {"captures": [], "instrument_with": inst1.model_dump(mode="json",
                                                                     exclude_defaults=True)}
    plans = {}
    for url, inst in ((archive_without, inst0), (archive_with, inst1)):
        plan = plans[url] = plan_images(url, site, inst, str(root / "sky"))
        fork = plan.fork()  # one process: one share of the run (one commit at the end)
        results = [ingest_capture(url, site.id, inst.model_dump_json(), cap, fork=fork,
                                  overwrite=True) for cap in plan.captures]
        record_results(plan, results, skip_bad=False)  # raises, naming the file, on bad input
    plan0 = plans[archive_without]
    import cv2

    h, w = inst0.height, inst0.width
    yy, xx = np.mgrid[0:h, 0:w]
    c0, r0 = inst0.circle_center_xy_px
    circle = (yy - r0) ** 2 + (xx - c0) ** 2 < inst0.circle_radius_px**2
    circle = cv2.erode(circle.astype(np.uint8), np.ones((2 * erode_px + 1,) * 2, np.uint8)) > 0
    acc = {"without": [], "with": []}
    for cap in plan0.captures:
        t = pd.Timestamp(cap["time"])
        stamp = to_utc_timestamp(t, source="capture time").strftime("%Y-%m-%dT%H-%M-%S")
        truth = np.load(root / "truth" / "sky_radiance" / f"{stamp}.npy")
        row = {"time": t.isoformat()}
        smooth = circle & smooth_mask(truth)
        for key, url in (("without", archive_without), ("with", archive_with)):
            rad = Archive(url, "r").radiance(site.id, inst0.id, to_naive_utc_timestamp(t))
            row[key] = radiometric_error(rad, truth, mask=circle)
            row[key]["smooth"] = radiometric_error(rad, truth, mask=smooth)
            acc[key].append(row[key])
        out["captures"].append(row)
    keys = ("median_abs_rel_error", "p90_abs_rel_error", "rbr_median_abs_rel_error")
    for key, rows in acc.items():
        out[key] = {k: float(np.mean([r[k] for r in rows])) for k in keys}
        out[key]["smooth"] = {k: float(np.mean([r["smooth"][k] for r in rows])) for k in keys}
    return out


DEMO_REDUCTION = {"image_size": [160, 160], "dark_every": 2, "repeats": {
    "dark": 5, "flat": 5, "linearity": 3, "hdr": 5, "stray": 1, "colour": 1}, "sky_captures": 2}
"""How :func:`demo_characterisation` shrinks configs/twin/characterise.yaml (a small lab)."""


def demo_characterisation(out_dir: str | Path, archive_url: str | None = None, *,
                          scene_path: str | None = None, compare: bool = True) -> dict:
    """A small characterisation of a twin camera for the demo: lab, figures, references.

    Writes a reduced lab of ``configs/twin/characterise.yaml`` (:data:`DEMO_REDUCTION`) to
    ``<out_dir>/lab``, characterises it, stores the references in ``archive_url`` (if given,
    site ``twin-lab``, valid from 2014-05-12), writes the figures and
    ``characterisation.html`` to ``<out_dir>/characterisation`` and, with ``compare``, ingests
    the lab's sky captures with and without the references against the true radiance.

    Returns
    -------
    dict (JSON-safe): ``results`` (the run's figures), ``truth`` (the planted ones), ``report``
    (paths), ``section`` (title, text, tables, figures for a report builder), ``ingest``
    (errors with and without references), ``references`` (ids), ``seconds`` per stage.
    """
    import yaml

    from skycast.characterise.report import characterisation_section
    from skycast.storage.configs import default_configs_dir
    from skycast.tasks.twin_lab import generate_lab

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    src = Path(scene_path) if scene_path else default_configs_dir() / "twin" / "characterise.yaml"
    cfg = yaml.safe_load(src.read_text())
    red = DEMO_REDUCTION
    cfg["camera"]["image_size"] = list(red["image_size"])
    cfg["sensor"]["hot_pixel_fraction"] = 0.002
    cfg["dark"]["exposure_times_ms"] = cfg["dark"]["exposure_times_ms"][:: red["dark_every"]]
    for k, n in red["repeats"].items():
        if cfg.get(k):
            cfg[k]["repeats"] = n
    if cfg.get("sky"):
        cfg["sky"]["times_utc"] = cfg["sky"]["times_utc"][: red["sky_captures"]]
    scene = out / "characterise-demo.yaml"
    scene.write_text(yaml.safe_dump(cfg, sort_keys=False))
    seconds = {}
    gen = generate_lab(str(scene), str(out / "lab"))
    seconds["twin_lab"] = gen["seconds"]
    t1 = time.perf_counter()
    opts = LabOptions(bayer=cfg["camera"].get("bayer_pattern", "RGGB"), ad_halves=True)
    run = characterise_lab(out / "lab", opts)
    seconds["characterise"] = round(time.perf_counter() - t1, 1)
    t2 = time.perf_counter()
    res = finish_run(run, opts, archive=archive_url, site=cfg["site"]["id"],
                     instrument=cfg["camera"]["id"],
                     valid_from=to_utc_timestamp("2014-05-12T00:00:00Z", source="time")
                     if archive_url else None,
                     report_dir=str(out / "characterisation"),
                     title="Characterisation of a twin camera (seed section 2.5)")
    seconds["report_and_references"] = round(time.perf_counter() - t2, 1)
    import json

    truth = json.loads((out / "lab" / "truth.json").read_text())
    figs = {k: Path(v).name for k, v in res["report"]["figures"].items()}
    section = characterisation_section(res, figs, truth=truth,
                                       title="Characterisation of a twin camera")
    comp = None
    if compare:
        t3 = time.perf_counter()
        comp = compare_ingest(out / "lab", run, str(out / "ingest-without.zarr"),
                              str(out / "ingest-with.zarr"))
        comp = {k: comp[k] for k in ("without", "with")}
        seconds["ingest_comparison"] = round(time.perf_counter() - t3, 1)
    seconds["total"] = round(time.perf_counter() - t0, 1)
    return {"results": {k: v for k, v in res.items() if k not in ("report",)},
            "truth": truth, "report": res["report"], "section": section, "ingest": comp,
            "references": res.get("references"), "seconds": seconds}
