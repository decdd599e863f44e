"""Write a characterisation scene's stacks as a lab would: ``skycast twin generate`` on a
``kind: characterisation`` scene.

Output folder layout (each frame a 16-bit PNG named ``<exposure in ms>ms_<repeat>.png``, the
lab-folder contract of :mod:`skycast.storage.lab_frames`)::

    dark/  flat/  linearity/  hdr/  stray/shaded/  stray/unshaded/  colour/ (+ patches.csv)
    sky/<YYYY-MM-DDTHH-MM-SS>_<ms>ms.png      timed brackets for ``skycast ingest images``
    instrument.yaml  site.yaml                the lab camera as a deployment would configure it
    truth.json                                the planted figures (skycast.twin.lab.lab_truth)
    truth/*.npy                               planted maps (bias, hot, prnu, flat, ...)
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from skycast.jsonable import clean_json as _jsonable
from skycast.storage.configs import read_text
from skycast.storage.lab_frames import write_lab_frame
from skycast.twin.lab import (
    chart_layout,
    instrument_yaml,
    lab_context,
    lab_frames,
    lab_truth,
    parse_lab_scene,
)

__all__ = ["generate_lab", "is_lab_scene_file"]


def is_lab_scene_file(scene_path: str) -> bool:
    """True when the scene file is a ``kind: characterisation`` scene."""
    import yaml

    try:
        data = yaml.safe_load(read_text(scene_path))
    except yaml.YAMLError:
        return False
    return isinstance(data, dict) and data.get("kind") == "characterisation"


def generate_lab(scene_path: str, out_dir: str, *, on_frame=None) -> dict:
    """Render every stack of the scene into ``out_dir`` (module docstring); returns a summary.

    ``on_frame(n_written)``, if given, is called after each frame (progress bars).
    """
    t0 = time.perf_counter()
    scene = parse_lab_scene(read_text(scene_path), source=str(scene_path))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = lab_context(scene)
    counts: dict[str, int] = {}
    n = 0
    for item in lab_frames(ctx):
        write_lab_frame(out / item.folder, item.exposure_ms, item.repeat, item.frame,
                        name=item.name)
        counts[item.folder] = counts.get(item.folder, 0) + 1
        n += 1
        if on_frame is not None:
            on_frame(n)
    figs, maps = lab_truth(ctx)
    tdir = out / "truth"
    for name, arr in maps.items():
        p = tdir / f"{name}.npy"
        p.parent.mkdir(parents=True, exist_ok=True)
        np.save(p, arr)
    if scene.colour is not None:
        from skycast.characterise.colour import COLORCHECKER_NAMES, reference_linear_rgb

        w, h = scene.camera.image_size
        rows = ["patch,name,row0,row1,col0,col1,r,g,b"]
        for i, (box, ref) in enumerate(zip(chart_layout((h, w)), reference_linear_rgb(),
                                           strict=True)):
            rows.append(f"{i},{COLORCHECKER_NAMES[i]},{box[0]},{box[1]},{box[2]},{box[3]},"
                        f"{ref[0]:.6f},{ref[1]:.6f},{ref[2]:.6f}")
        (out / "colour" / "patches.csv").write_text("\n".join(rows) + "\n")
    (out / "instrument.yaml").write_text(instrument_yaml(scene))
    s = scene.site
    (out / "site.yaml").write_text(f"id: {s.id}\nlatitude: {s.latitude}\nlongitude: "
                                   f"{s.longitude}\naltitude_m: {s.altitude_m}\n")
    (out / "truth.json").write_text(json.dumps(_jsonable({"scene": scene.id, **figs}),
                                               indent=1) + "\n")
    return {"out": str(out), "scene": scene.id, "frames": n, "stacks": counts,
            "seconds": round(time.perf_counter() - t0, 1)}
