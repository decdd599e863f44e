"""A configuration that shipped with the project never produces a partial day on its own scenes
(issue 25, item 3).

Every shipped nightly config whose site has a twin source (``configs/nightly/*.yaml``; today
``example.yaml``, the demo twin ``configs/twin/demo.yaml``) runs through ``skycast reprocess``
as a real process, with every stage and option of the config as shipped: the stereo pair, the
forecast domain, the calibration refresh and the clear-sky library. The one change, stated: the
scene is rendered at no more than ``SIZE`` px (the demo's 320 px scaled, centres with it),
and for a config with the calibrate stage one image every ``CADENCE_S`` s over ``HOURS`` h
centred on the solar noon (the demo scene: 30 s over 1.5 h; the calibration stage fits a
camera from the sun's arc over the day, seed chapter 3, which a 1.5 h window does not hold, so
the window is the daylight one of the benchmark day, BENCHMARKS.md "Nightly run"); a config
without it (``twin-months.yaml``, its scene already reduced) keeps its scene's window. The run must exit 0 (not 3, partial) with every stage of the day
``done`` and no gap in its result. ``python tests/flows/test_shipped_nightly.py`` runs the same
and prints one line per config (docs/NIGHTLY.md quotes it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from skycast.twin.scene import rescale_cameras

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
DAY = "2014-05-13"  # the day of docs/NIGHTLY.md's reprocess example
SIZE = int(os.environ.get("SKYCAST_SHIPPED_SIZE", "128"))
HOURS = float(os.environ.get("SKYCAST_SHIPPED_HOURS", "10"))
CADENCE_S = float(os.environ.get("SKYCAST_SHIPPED_CADENCE_S", "300"))


def _twin_configs() -> list[Path]:
    """The shipped nightly configs with a twin source."""
    out = []
    for p in sorted((CONFIGS / "nightly").glob("*.yaml")):
        cfg = yaml.safe_load(p.read_text())
        if any(src.get("kind") == "twin" for s in cfg.get("sites", [])
               for src in s.get("sources", [])):
            out.append(p)
    return out


def reduced_scene(scene: Path, folder: Path, *, calibrate: bool = True) -> Path:
    """The scene at no more than ``SIZE`` px; with the calibrate stage (``calibrate``), one
    image every ``CADENCE_S`` s over ``HOURS`` h centred on 20:00 UTC (the arc the fit needs),
    else the scene's own window and cadence; everything else as shipped."""
    sc = yaml.safe_load(scene.read_text())
    if calibrate:
        sc["hours"], sc["cadence_s"] = HOURS, CADENCE_S
        # centred on 20:00 UTC: the demo site's solar noon is about 19:50 UTC (the one shipped
        # config with the calibrate stage; the window docs/NIGHTLY.md's measured run had)
        sc["start_hour_utc"] = 20.0 - HOURS / 2
    rescale_cameras(sc, SIZE, enlarge=False)
    p = folder / f"reduced-{scene.name}"
    p.write_text(yaml.safe_dump(sc))
    return p


def reduced_config(config: Path, folder: Path) -> Path:
    """The shipped config with each twin source's scene replaced by its :func:`reduced_scene`
    (other paths made absolute against the configs folder, as the command resolves them)."""
    cfg = yaml.safe_load(config.read_text())
    calibrate = "calibrate" in cfg.get("stages", ["calibrate"])
    for site in cfg["sites"]:
        for src in site.get("sources", []):
            if src.get("kind") == "twin":
                src["scene"] = str(reduced_scene(CONFIGS / src["scene"], folder,
                                                 calibrate=calibrate))
        pairs = site.get("options", {}).get("height", {}).get("pairs")
        if pairs:
            site["options"]["height"]["pairs"] = [str(CONFIGS / p) for p in pairs]
    p = folder / config.name
    p.write_text(yaml.safe_dump(cfg))
    return p


def run_shipped(config: Path, folder: Path) -> tuple[int, dict, str]:
    """``skycast reprocess`` of the reduced config over ``DAY``: exit code, JSON, stderr."""
    folder.mkdir(parents=True, exist_ok=True)
    cfg = reduced_config(config, folder)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "skycast.flows.cli", "reprocess", "--archive",
                           str(folder / "a.zarr"), "--config", str(cfg), "--start", DAY,
                           "--end", DAY, "--engine", "local", "--json"], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=3600)
    try:
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        out = {}
    return proc.returncode, out, proc.stderr


def test_what_an_instrument_cannot_have_is_no_gap():
    """The gaps of a site-day (flows.nightly_gaps): a skipped instrument is one, a stage the
    config did not set up is none, and neither is what an instrument cannot have by its kind
    (``not applicable``: the calibrate stage's record of a shadowband camera, whose sun is
    never in view; recorded as ``skipped`` it made every day of the shipped config partial,
    which the slow test below runs)."""
    from skycast.flows.nightly_gaps import site_day_gaps

    res = [{"site": "s", "day": "2014-05-13", "stages": {
        "calibrate": {"status": "done", "result": {
            "usi1": {"status": "fitted"},
            "tsi1": {"status": "not applicable", "reason": "shadowband camera: the sun is "
                     "never in view, so there is no sun track to fit"}}},
        "height": {"status": "skipped", "reason": "no stereo pair configured"},
        "forecast": {"status": "done", "result": {
            "usi1": {"status": "skipped", "reason": "no cloud_class/usi1 product"}}}}}]
    assert site_day_gaps(res) == [{"stage": "forecast", "site": "s", "day": "2014-05-13",
                                   "instrument": "usi1",
                                   "reason": "no cloud_class/usi1 product"}]


def test_the_shipped_twin_configs_are_found():
    """The slow test below has something to run (a shipped config with a twin scene)."""
    found = _twin_configs()
    assert CONFIGS / "nightly" / "example.yaml" in found


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("config", _twin_configs(), ids=lambda p: p.stem)
def test_a_shipped_config_never_produces_a_partial_day_on_its_scene(config, tmp_path):
    rc, out, err = run_shipped(config, tmp_path)
    assert rc == 0, f"exit {rc} (3: partial): {out.get('partial')}\n{err[-3000:]}"
    assert out.get("partial") in (None, []), out.get("partial")
    assert out["failed"] == [], out["failed"]
    for sd in out["site_days"]:
        assert all(v == "done" for v in sd["stages"].values()), sd


if __name__ == "__main__":  # pragma: no cover - the figures of docs/NIGHTLY.md
    import tempfile
    import time

    import skycast  # noqa: F401 - the installed package before tests/ (its skycast/)

    for cfg in _twin_configs():
        t0 = time.perf_counter()
        rc, out, err = run_shipped(cfg, Path(tempfile.mkdtemp(prefix="shipped-nightly-")))
        stages = {k: v for sd in out.get("site_days", []) for k, v in sd["stages"].items()}
        print(f"{cfg.name} on its scene ({SIZE} px, {CADENCE_S:g} s over {HOURS:g} h, {DAY}): "
              f"exit {rc}, {time.perf_counter() - t0:.0f} s, stages {stages}, partial "
              f"{out.get('partial') or []}, version {out.get('version')}", flush=True)
