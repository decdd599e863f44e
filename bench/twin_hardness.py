"""How hard the twin's skies are for motion: truth persistence and truth advection curves.

For each archive-twin scene (``configs/twin/<id>.yaml``), the truth cloud mask of its first
camera (a ray is cloud where its vertical optical depth, summed over the layers, is at least
``CLOUD_MIN_OPTICAL_DEPTH`` = 0.1: the twin's optical-depth rule, without the visibility
test of the rendered truth class) at issue times every ``--step-s`` seconds, and at
1 / 2 / 5 / 10 min after each:

- ``truth_persistence``: mean agreement of the mask at ``t + h`` with the mask at ``t``;
- ``truth_advection``: the same with the mask at ``t`` carried along each layer's true
  velocity to ``t + h`` (every layer's field frozen at ``t``, moved to ``t + h``): what
  perfect vectors would score, the ceiling of any advection;
- ``cloud_fraction``: the mean cloud fraction at the issue times.

Pixels within 75 deg of the zenith only, as bench/motion_curves.py scores its synthetic
cases. The camera is the scene's first, downsized to ``--size`` pixels (the geometry is
the scene's). Beside them, the held-out real day's persistence of detector masks
(0.864 / 0.822 / 0.769 / 0.739, issue "real skies"; a detector's masks, so not the same
quantity: read the two as an order of magnitude).

    python bench/twin_hardness.py [--scenes motion-calibrated,motion-cumulus,demo] [--size 160]

A scene may also be given as a path to its YAML file.

Prints one JSON object; fails nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

HORIZONS_MIN = [1, 2, 5, 10]
REAL_DAY_PERSISTENCE = [0.864, 0.822, 0.769, 0.739]


def _moved_layers(state, dt_s: float):
    """``state``'s layer snapshots moved on by ``dt_s`` along each layer's wind (frozen)."""
    from skycast.twin.clouds import LayerSnapshot

    return tuple(LayerSnapshot(s.layer, s.time_s, s.tau,
                               (s.offset_m[0] + s.layer.velocity_ms[0] * dt_s,
                                s.offset_m[1] + s.layer.velocity_ms[1] * dt_s))
                 for s in state.layers)


def curves(scene_id: str, *, size_px: int, step_s: float, minutes: float) -> dict:
    from skycast.twin.render import CLOUD_MIN_OPTICAL_DEPTH, prepare_camera, trace_radiance
    from skycast.twin.scene import parse_scene
    from skycast.twin.world import TwinWorld

    path = (Path(scene_id) if scene_id.endswith((".yaml", ".yml"))
            else ROOT / "configs" / "twin" / f"{scene_id}.yaml")
    scene = parse_scene(path.read_text(), source=str(path))
    cam = scene.cameras[0].model_copy(update={"image_size": (size_px, size_px)})
    view = prepare_camera(cam)
    sel = view.zenith_deg[view.valid] <= 75.0
    world = TwinWorld(scene)
    day = pd.Timestamp("2014-05-13", tz="UTC")
    t0 = day + pd.Timedelta(hours=scene.start_hour_utc)
    issues = t0 + pd.to_timedelta(np.arange(0.0, minutes * 60.0 + 1e-9, step_s), unit="s")

    def mask(state):
        return trace_radiance(view, state).tau[sel] >= CLOUD_MIN_OPTICAL_DEPTH

    pers = {h: [] for h in HORIZONS_MIN}
    adv = {h: [] for h in HORIZONS_MIN}
    cf = []
    for t in issues:
        s0 = world.state(t)
        m0 = mask(s0)
        cf.append(float(m0.mean()))
        for h in HORIZONS_MIN:
            sh = world.state(t + pd.Timedelta(minutes=h))
            mh = mask(sh)
            pers[h].append(float(np.mean(m0 == mh)))
            moved = dataclasses.replace(sh, layers=_moved_layers(s0, 60.0 * h))
            adv[h].append(float(np.mean(mask(moved) == mh)))
    return {"scene": scene_id, "layers": [lay.id for lay in scene.layers],
            "issues": len(issues), "step_s": step_s, "size_px": size_px,
            "cloud_fraction": round(float(np.mean(cf)), 3),
            "truth_persistence": [round(float(np.mean(pers[h])), 4) for h in HORIZONS_MIN],
            "truth_advection": [round(float(np.mean(adv[h])), 4) for h in HORIZONS_MIN]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="motion-calibrated,motion-cumulus,demo")
    ap.add_argument("--size", type=int, default=160, help="camera size [px]")
    ap.add_argument("--step-s", type=float, default=120.0, help="between issue times [s]")
    ap.add_argument("--minutes", type=float, default=50.0, help="span of the issue times")
    a = ap.parse_args(argv)
    t = time.perf_counter()
    out = {"horizons_min": HORIZONS_MIN,
           "real_day_detector_persistence": REAL_DAY_PERSISTENCE,
           "rule": "cloud: vertical optical depth >= 0.1; pixels within 75 deg of zenith",
           "scenes": [curves(s, size_px=a.size, step_s=a.step_s, minutes=a.minutes)
                      for s in a.scenes.split(",") if s]}
    out["seconds"] = round(time.perf_counter() - t, 1)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
