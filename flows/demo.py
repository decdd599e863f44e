"""The main job on the embedded defaults: ``skycast demo`` (README's first command).

One Prefect flow on Prefect's temporary local server and a local Dask cluster:

1. the synthetic twin (``configs/twin/demo.yaml``): one site with two USI-like HDR cameras
   about 1 km apart and a TSI-like camera, six pyranometers, a PV plant and a ceilometer, 90
   minutes at 30 s, rendered in parallel on Dask into the archive with its ground truth; the
   raw 12-bit brackets go through the same HDR chain as a real camera's (seed chapter 2);
2. calibration (seed chapter 3) of every twin camera from its own images of a clear day before
   (``configs/twin/demo-sun-track.yaml``, one image every 10 min: the sun's arc over a day is
   what the fit needs), compared with the twin's true camera model;
3. real data (when ``../shared/data`` or ``--data`` is present): the WAHRSIS stereo pair is
   ingested as HDR (camera response recovered from each 8-bit JPEG bracket, seed chapter 2),
   and the real sensor files (HOPE-Melpitz 1 Hz network, PV-plant combiner boxes, MIDC, SRML,
   SURFRAD, ARM SIRS and TSI sky cover) become ``(time, station)`` tables;
4. detection, motion, height (the twin pair and the real WAHRSIS pair), a characterisation of a
   twin camera's lab and, where installed, forecasts and their verification
   (:mod:`skycast.flows.demo_stages`);
5. the report is written to ``--out`` by ``skycast.tasks.demo_report``: ``report.html`` (one
   self-contained page, figures inline) and ``report.md`` with the figures beside it, one section
   each for the stages, the calibration's evaluation against truth, the archive summary, the
   quarantine, camera previews and station time series.

Every stage reads and writes the archive by URI; nothing here holds science.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from skycast.flows.runtime import configure_prefect, dask_task_runner

configure_prefect()

from prefect import flow  # noqa: E402

from skycast.flows.calibrate import calibrate_site_flow  # noqa: E402
from skycast.flows.ingest import ingest_images_flow, ingest_sensors_flow  # noqa: E402
from skycast.flows.twin import _flow as _twin_flow  # noqa: E402
from skycast.storage.configs import default_configs_dir  # noqa: E402

CONFIGS = default_configs_dir()


@dataclass
class SensorSource:
    """One real sensor file of the demo and where it goes in the archive."""

    relpath: str
    format: str
    site: str
    network: str
    config: str | None = None
    options: dict = field(default_factory=dict)


# Real recorded files shipped beside the project (see ../shared/data/README.md for sources).
SENSOR_SOURCES: tuple[SensorSource, ...] = (
    SensorSource("irradiance/hope-melpitz/hope_melpitz_1s.h5", "hope-melpitz", "melpitz",
                 "hope-melpitz", "sensors/hope-melpitz.yaml"),
    SensorSource("irradiance/pv-plant/sample_plant_1.h5", "pv-plant", "pv-plant-1", "pv-plant",
                 "sensors/pv-plant.yaml"),
    SensorSource("irradiance/pvlib-tests/midc_20181014.txt", "midc", "midc-bms", "midc"),
    SensorSource("irradiance/pvlib-tests/SRML-day-EUPO1801.txt", "srml", "srml-eupo", "srml"),
    SensorSource("irradiance/pvlib-tests/surfrad-slv16001.dat", "surfrad", "surfrad-slv",
                 "surfrad"),
    SensorSource("irradiance/arm/sgpsirsE13.b1.20190101.000000.cdf", "arm", "arm-sgp",
                 "sirs-e13"),
    SensorSource("irradiance/arm/enatsiskycoverC1.b1.20230307.082100.cdf", "arm", "arm-ena",
                 "tsi-skycover"),
)

WAHRSIS = (("wahrsis3", "wahrsis-stereo/wahrsis3"), ("wahrsis4", "wahrsis-stereo/wahrsis4"))


DEMO_SCENE = CONFIGS / "twin" / "demo.yaml"
SUN_TRACK_SCENE = CONFIGS / "twin" / "demo-sun-track.yaml"
DEMO_DATE = "2014-05-13"
DEMO_SITE = "twin-ucsd"  # the site id of configs/twin/demo.yaml


def _twin_stages(archive: str, scene: str, date: str, dask_address: str) -> dict:
    """Generate the twin archive, then calibrate every twin camera from the sun in its own
    images (blind); the comparison with its true camera is evaluation against truth."""
    import pandas as pd

    from skycast.errors import SkycastError
    from skycast.storage.configs import load_config
    from skycast.tasks.report import calibration_vs_truth
    from skycast.twin.scene import TwinScene

    runner = dask_task_runner(dask_address)
    twin = _twin_flow().with_options(task_runner=runner)
    stages: dict[str, object] = {}
    cal_day = (pd.Timestamp(date) - pd.Timedelta(days=1)).strftime("%Y-%m-%d")
    t0 = time.perf_counter()
    stages["twin/sun-track"] = twin(str(SUN_TRACK_SCENE), archive, cal_day, 1)
    stages["twin/sun-track"]["seconds"] = round(time.perf_counter() - t0, 1)
    t0 = time.perf_counter()
    stages["twin"] = twin(scene, archive, date, 1)
    stages["twin"]["seconds"] = round(time.perf_counter() - t0, 1)
    sc = load_config(scene, TwinScene)
    calib = calibrate_site_flow.with_options(task_runner=runner)
    for cam in sc.cameras:
        t0 = time.perf_counter()
        name = f"calibrate/{cam.id}"
        if cam.kind == "tsi":
            stages[name] = {"skipped": "the shadowband always covers the sun, so there is no "
                            "sun track to fit (sun-based calibration needs the sun in view)"}
            continue
        try:
            res = calib(archive, sc.site.id, cal_day, cal_day, instrument=cam.id, kind="hdr")
            stages[name] = {**calibration_vs_truth(archive, sc.site.id, cam.id),
                            "model_stage": res.get("stage"),
                            "seconds": round(time.perf_counter() - t0, 1)}
        except SkycastError as exc:  # e.g. too few sun detections on a cloudy day
            stages[name] = {"skipped": str(exc)}
    return stages


@flow(name="skycast-demo", log_prints=False)
def demo_flow(archive: str, data_dir: str | None, dask_address: str, reduce: int = 4,
              scene: str | None = str(DEMO_SCENE), date: str = DEMO_DATE,
              work_dir: str | None = None, science: bool = True) -> tuple[dict, dict]:
    """Run every stage that exists into ``archive``; return what each stage did and the
    report content of the science stages (:func:`skycast.flows.demo_stages.science_stages`).

    Parallel subflows map their tasks onto the Dask scheduler at ``dask_address``.
    ``work_dir`` holds files written beside the archive (the characterisation lab);
    ``science=False`` stops after ingestion and calibration.
    """
    stages: dict[str, object] = {}
    if scene:
        stages.update(_twin_stages(archive, scene, date, dask_address))
    images_flow = ingest_images_flow.with_options(task_runner=dask_task_runner(dask_address))
    if data_dir:
        data = Path(data_dir)
        for inst, rel in WAHRSIS:
            folder = data / rel
            if folder.is_dir():
                t0 = time.perf_counter()
                res = images_flow(archive, str(CONFIGS / "sites" / "wahrsis-ntu.yaml"),
                                         str(CONFIGS / "instruments" / f"{inst}.yaml"),
                                         str(folder), reduce=reduce)
                stages[f"images/{inst}"] = {**res, "seconds": round(time.perf_counter() - t0, 1)}
        for src in SENSOR_SOURCES:
            path = data / src.relpath
            if not path.is_file():
                continue
            t0 = time.perf_counter()
            res = ingest_sensors_flow(
                archive, [str(path)], src.site, src.network, format=src.format,
                network_config=str(CONFIGS / src.config) if src.config else None, skip_bad=True,
                options=src.options or None)
            stages[f"sensors/{src.site}/{src.network}"] = {
                "stations": res[0]["n_station"], "times": res[0]["n_time"],
                "seconds": round(time.perf_counter() - t0, 1)}
    sections: dict[str, dict] = {}
    if science:
        from skycast.flows.demo_stages import science_stages

        more, sections = science_stages(archive, work_dir or str(Path("out") / "demo"),
                                        data_dir, dask_address, site=DEMO_SITE, day=date,
                                        twin=bool(scene))
        stages.update(more)
    return stages, sections


def run_demo(archive: str, data_dir: str | None, *, reduce: int = 4,
             dask_address: str | None = None, n_workers: int | None = None,
             scene: str | None = str(DEMO_SCENE), date: str = DEMO_DATE,
             work_dir: str | None = None, science: bool = True) -> tuple[dict, dict]:
    """Run :func:`demo_flow` on an existing Dask scheduler, or on one local cluster for all
    stages; returns ``(stages, sections)``."""
    kw = {"reduce": reduce, "scene": scene, "date": date, "work_dir": work_dir,
          "science": science}
    if dask_address:
        return demo_flow(archive, data_dir, dask_address, **kw)
    from distributed import LocalCluster

    n = n_workers or min(4, os.cpu_count() or 1)
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit="3GB",
                      dashboard_address=None) as cluster:
        return demo_flow(archive, data_dir, cluster.scheduler_address, **kw)
