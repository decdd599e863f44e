"""CPU cost per image pair of the nightly motion stage's path (seed section 4.3, table 4.1).

The path of ``stage_motion`` (:mod:`skycast.tasks.nightly_image_stages`) on an archive that
holds images: :func:`skycast.tasks.motion.plan_motion` and ``block_heights``, then
``estimate_block`` per block (each image read, detected and mapped onto the cloud plane once;
the default method's vector and the NCC vectors of every consecutive pair) and
``finish_motion`` (level-2 screening, the eq. 4.2 filter, the two-layer split, the product
written). CPU seconds of this single-threaded process (``time.process_time``: the figure that
survives a shared machine) per pair, per instrument, and, with ``--parts``, the per-pair CPU of
each step on the first block (read and decode, ``detect_frame`` and the cloud-map remap, the
method, the NCC vectors, the layer split).

``--against REV`` measures the same blocks, in this process and alternated (``--rounds``
times, the least CPU of each kept, caches warm: the steady state of a long day), through the
motion code of git revision ``REV`` (its ``tasks/motion.py``, the NCC vectors of
``skycast/motion/ncc.py``, the layer split of ``skycast/motion/layers.py`` and the dense
methods' scaling and textured cells of ``skycast/motion/flow.py``) and through the current
code, and says whether their per-pair records are identical.

The archive is copied into a temporary folder first (the stage writes ``motion/<instrument>``)
unless ``--in-place``; ``--seed-calibration`` stores the twin's true cameras as calibrations
there first (as ``bench/nightly.py --seed-calibration``; products then carry ``_truth`` names).

    python bench/motion_stage.py --archive /work/nday/day-2h-30s-1000-src.zarr \\
        --seed-calibration --parts
    python bench/motion_stage.py --archive A --seed-calibration --against 892aa66

Prints one JSON object; fails nothing.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(ROOT / "bench") not in sys.path:
    sys.path.insert(0, str(ROOT / "bench"))


def _blocks(url: str, site: str, inst: str, block_size: int, max_pairs: int | None):
    """:func:`skycast.tasks.motion.plan_motion`'s blocks, cut to the first ``max_pairs``."""
    from skycast.tasks.motion import plan_motion

    blocks = plan_motion(url, site, inst, block_size=block_size)
    if max_pairs:
        flat = [t for b in blocks for t in (b if b is blocks[0] else b[1:])][: max_pairs + 1]
        blocks = [flat[i: i + block_size + 1] for i in range(0, len(flat) - 1, block_size)]
    return blocks


def _stage(url: str, site: str, inst: str, method: str, block_size: int,
           max_pairs: int | None) -> dict:
    from skycast.storage.archive import Archive
    from skycast.tasks.motion import (
        block_heights,
        estimate_block,
        finish_motion,
        heights_source,
    )
    from skycast.tasks.nightly_context import camera_source

    arc = Archive(url, "r")
    camera = camera_source(arc, site, inst, "auto")
    if camera is None:
        return {"status": "skipped", "reason": "no calibration and no nominal camera"}
    c0 = time.process_time()
    blocks = _blocks(url, site, inst, block_size, max_pairs)
    hs = block_heights(arc, site, blocks, None)
    c1 = time.process_time()
    recs = [r for b, (h, _) in zip(blocks, hs, strict=True)
            for r in estimate_block(url, site, inst, b, method=method, height_m=h,
                                    camera=camera)]
    c2 = time.process_time()
    fin = finish_motion(url, site, inst, recs, method=method, height_m=hs[0][0],
                        height_source=heights_source(hs), camera=camera)
    c3 = time.process_time()
    n = len(recs)
    return {"camera": camera, "pairs": n, "blocks": len(blocks),
            "plan_cpu_s": round(c1 - c0, 3), "estimate_cpu_s": round(c2 - c1, 2),
            "finish_cpu_s": round(c3 - c2, 2),
            "estimate_cpu_ms_per_pair": round((c2 - c1) / n * 1e3, 1),
            "finish_cpu_ms_per_pair": round((c3 - c2) / n * 1e3, 1),
            "cpu_ms_per_pair": round((c3 - c0) / n * 1e3, 1),
            "accepted": fin["accepted"], "median_u": fin["median_u"],
            "median_v": fin["median_v"], "product": fin["product"]}


def _parts(url: str, site: str, inst: str, method: str, n_images: int) -> dict:
    """Per-pair CPU ms of each step of ``estimate_block`` on the first ``n_images``."""
    import numpy as np
    import pandas as pd

    from skycast.motion.cloudmap import smooth_map
    from skycast.motion.interface import get_method
    from skycast.motion.layers import LAYER_VECTOR_STEP_PX, resolve_layers
    from skycast.motion.ncc import TileVectors, ncc_vectors
    from skycast.storage.archive import Archive
    from skycast.tasks import motion as M
    from skycast.tasks.nightly_context import camera_source

    arc = Archive(url, "r")
    camera = camera_source(arc, site, inst, "auto")
    times = M.plan_motion(url, site, inst, block_size=n_images - 1)[0]
    h = M.block_heights(arc, site, [times], None)[0][0]
    M._camera_view.cache_clear()
    M._projector_for.cache_clear()
    c = time.process_time()
    proj, sky, kind, band = M._projector(url, site, inst, camera, float(h), 256)
    setup = time.process_time() - c
    slots = M._finished_slots(arc, site, inst, times)
    tm = dict.fromkeys(("read_decode", "detect_frame_and_map", "method", "ncc_vectors",
                        "layers"), 0.0)
    maps, fn, vecs = [], get_method(method), []
    for s in slots:
        c = time.process_time()
        rgb = arc.radiance_slot(site, inst, s)[..., :3]
        enc = arc.image_encoding(site, inst, slot=s)
        tm["read_decode"] += time.process_time() - c
        c = time.process_time()
        maps.append(M._frame_of(rgb, enc, pd.Timestamp(times[len(maps)]), proj, sky, band)[0])
        tm["detect_frame_and_map"] += time.process_time() - c
    dx = proj.grid.spacing_m
    sm = [None] * len(maps)
    for i in range(1, len(maps)):
        c = time.process_time()
        fn(maps[i - 1], maps[i], 30.0, spacing_m=dx)
        tm["method"] += time.process_time() - c
        c = time.process_time()
        sm[i - 1] = smooth_map(maps[i - 1], 1.0) if sm[i - 1] is None else sm[i - 1]
        sm[i] = smooth_map(maps[i], 1.0)
        vecs.append(ncc_vectors(sm[i - 1], sm[i], 30.0, spacing_m=dx,
                                step_px=LAYER_VECTOR_STEP_PX))
        tm["ncc_vectors"] += time.process_time() - c
    for i in range(len(vecs)):
        win = vecs[max(0, i - 4): i + 1]
        cat = {k: np.concatenate([getattr(v, k) for v in win]) for k in
               ("u_ms", "v_ms", "corr", "flags")}
        z = np.zeros(cat["u_ms"].size)
        c = time.process_time()
        resolve_layers(TileVectors(z, z, z, z, cat["u_ms"], cat["v_ms"], cat["corr"],
                                   cat["flags"], z.size, 30.0, 1.0))
        tm["layers"] += time.process_time() - c
    n = len(maps) - 1
    out = {f"{k}_cpu_ms_per_pair": round(v / n * 1e3, 1) for k, v in tm.items()}
    out["read_decode_cpu_ms_per_pair"] = round(tm["read_decode"] / len(maps) * 1e3, 1)
    out["detect_frame_and_map_cpu_ms_per_pair"] = round(
        tm["detect_frame_and_map"] / len(maps) * 1e3, 1)
    out["camera_setup_cpu_ms_once"] = round(setup * 1e3, 1)
    out["pairs"] = n
    out["note"] = "read and detect are per image: one image per pair (each image once)"
    return out


def _module_at(rev: str, path: str, name: str):
    """The file ``path`` of git revision ``rev`` loaded as module ``name``."""
    import importlib.util
    import subprocess

    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True,
                         capture_output=True, text=True).stdout
    folder = Path(tempfile.mkdtemp(prefix="skycast-bench-rev-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    tmp = folder / f"{name}.py"
    tmp.write_text(src)
    spec = importlib.util.spec_from_file_location(name, tmp)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _against(url: str, site: str, inst: str, method: str, block_size: int, rev: str,
             rounds: int, max_pairs: int | None = None) -> dict:
    """Steady-state CPU per pair of REV's motion path and the current one (module docstring)."""
    import skycast.motion.flow as flow_now
    import skycast.motion.layers as lay_now
    import skycast.motion.ncc as ncc_now
    from skycast.storage.archive import Archive
    from skycast.tasks import motion as now
    from skycast.tasks.nightly_context import camera_source

    old = {"motion": _module_at(rev, "tasks/motion.py", "motion_at_rev"),
           "ncc": _module_at(rev, "skycast/motion/ncc.py", "ncc_at_rev"),
           "layers": _module_at(rev, "skycast/motion/layers.py", "layers_at_rev"),
           "flow": _module_at(rev, "skycast/motion/flow.py", "flow_at_rev")}
    # the functions the task and method modules look up at call time: REV's or the current
    swap = [(ncc_now, "ncc", "ncc_vectors"), (lay_now, "layers", "resolve_layers"),
            *((flow_now, "flow", f) for f in ("to_uint8_pair", "textured_cells",
                                              "representative_velocity"))]
    keep = [getattr(mod, f) for mod, _, f in swap]
    arc = Archive(url, "r")
    camera = camera_source(arc, site, inst, "auto")
    blocks = _blocks(url, site, inst, block_size, max_pairs)
    hs = now.block_heights(arc, site, blocks, None)

    def run(mod, at_rev: bool):
        for (m, name, f), now_f in zip(swap, keep, strict=True):  # (REV may lack one)
            setattr(m, f, getattr(old[name], f, now_f) if at_rev else now_f)
        c0 = time.process_time()
        recs = [r for b, (h, _) in zip(blocks, hs, strict=True)
                for r in mod.estimate_block(url, site, inst, b, method=method, height_m=h,
                                            camera=camera)]
        c1 = time.process_time()
        mod.finish_motion(url, site, inst, recs, method=method, height_m=hs[0][0],
                          height_source=now.heights_source(hs), camera=camera)
        c2 = time.process_time()
        return c1 - c0, c2 - c1, recs

    try:
        setup = {}
        now._camera_view.cache_clear()  # both cold: the per-process camera setup
        now._projector_for.cache_clear()
        for name, mod in (("rev", old["motion"]), ("current", now)):
            c = time.process_time()
            mod._projector(url, site, inst, camera, float(hs[0][0]), 256)
            setup[name] = round((time.process_time() - c) * 1e3, 1)
        best = {"rev": [np.inf, np.inf], "current": [np.inf, np.inf]}
        same = True
        for _ in range(rounds):
            got = {}
            for name, mod in (("rev", old["motion"]), ("current", now)):
                e, f, got[name] = run(mod, name == "rev")
                best[name] = [min(best[name][0], e), min(best[name][1], f)]
            same = same and got["rev"] == got["current"]
    finally:
        for (m, _, f), now_f in zip(swap, keep, strict=True):
            setattr(m, f, now_f)
    n = sum(len(b) - 1 for b in blocks)
    return {"rev": rev, "pairs": n, "camera": camera, "camera_setup_cpu_ms_once": setup,
            **{f"{k}_cpu_ms_per_pair": {name: round(v[i] / n * 1e3, 1)
                                        for name, v in best.items()}
               for i, k in enumerate(("estimate", "finish"))},
            "total_cpu_ms_per_pair": {name: round(sum(v) / n * 1e3, 1)
                                      for name, v in best.items()},
            "records_identical": bool(same)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--archive", required=True, help="an archive holding images (copied first)")
    ap.add_argument("--site", default="twin-ucsd")
    ap.add_argument("--instruments", default=None, help="comma-separated (default: all)")
    ap.add_argument("--method", default=None, help="motion method (default: the default)")
    ap.add_argument("--block-size", type=int, default=30)
    ap.add_argument("--max-pairs", type=int, default=None,
                    help="only the first N pairs of each instrument")
    ap.add_argument("--seed-calibration", action="store_true",
                    help="store the twin's true cameras as calibrations in the copy first")
    ap.add_argument("--day", default="2014-05-13", help="valid-from day of seeded calibrations")
    ap.add_argument("--parts", action="store_true", help="also the per-step CPU of a block")
    ap.add_argument("--parts-images", type=int, default=21)
    ap.add_argument("--against", default=None, metavar="REV",
                    help="also REV's motion code on the same blocks, alternated in-process")
    ap.add_argument("--rounds", type=int, default=2, help="alternations of --against")
    ap.add_argument("--in-place", action="store_true",
                    help="run on --archive itself (it gets motion products)")
    a = ap.parse_args(argv)
    import cv2

    from skycast.motion.interface import DEFAULT_METHOD
    from skycast.storage.archive import Archive

    cv2.setNumThreads(1)
    method = a.method or DEFAULT_METHOD
    res: dict = {"bench": "motion_stage", "archive": a.archive, "method": method,
                 "cpu_count": os.cpu_count(),
                 "load_average_1min_at_start": round(os.getloadavg()[0], 2)}
    tmp = None
    url = a.archive
    try:
        if not a.in_place:
            tmp = Path(tempfile.mkdtemp(prefix="skycast-bench-motion-"))
            url = str(tmp / "work.zarr")
            shutil.copytree(a.archive, url)
        if a.seed_calibration:
            from nightly import _seed_calibrations

            res["calibration_seeded_from_truth"] = _seed_calibrations(url, a.site, a.day)
        insts = a.instruments.split(",") if a.instruments else Archive(url, "r").instruments(
            a.site)
        res["instruments"] = {}
        for inst in insts:
            try:
                res["instruments"][inst] = _stage(url, a.site, inst, method, a.block_size,
                                                  a.max_pairs)
                if a.against:
                    res["instruments"][inst]["against"] = _against(
                        url, a.site, inst, method, a.block_size, a.against, a.rounds,
                        a.max_pairs)
                if a.parts:
                    res["instruments"][inst]["parts"] = _parts(url, a.site, inst, method,
                                                               a.parts_images)
            except Exception as exc:  # a bench reports, it fails nothing
                res["instruments"][inst] = {"status": "failed", "reason": repr(exc)}
        done = [r for r in res["instruments"].values() if "pairs" in r]
        if done:
            n = sum(r["pairs"] for r in done)
            cpu = sum(r["plan_cpu_s"] + r["estimate_cpu_s"] + r["finish_cpu_s"] for r in done)
            res["pairs"] = n
            res["cpu_ms_per_pair"] = round(cpu / n * 1e3, 1)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    res["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
