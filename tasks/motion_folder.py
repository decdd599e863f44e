"""Folder mode of the motion stage: ``skycast motion-folder IMAGES_DIR --time-pattern P``.

Reads a folder of timestamped whole-sky images (``skycast.storage.image_folder``), finds the sky
region and the assumed equisolid geometry from the images (``skycast.motion.folder``), prepares
every frame (cloud mask, maps) in a pool of worker processes, then estimates the motion of each
consecutive pair and scores the advected mask against persistence at each horizon. Returns the
JSON-safe summary of the CLI contract; no Prefect (a short interactive check).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from skycast.errors import BadInputError
from skycast.motion.folder import is_daytime_sample
from skycast.storage.image_folder import list_timed_images, read_rgb

__all__ = ["run_motion_folder"]

_GEOM = None


def _init_worker(geom) -> None:
    from skycast.tasks.threads import single_threaded

    global _GEOM
    single_threaded()
    _GEOM = geom


def _prepare_chunk(paths: list[str], max_side_px: int, detect_method: str | None):
    from skycast.motion.folder import prepare_frame

    out = []
    for p in paths:
        rgb = read_rgb(p, max_side_px=max_side_px)
        if rgb is None or rgb.shape[:2] != _GEOM.shape:
            out.append(None)
            continue
        out.append(prepare_frame(rgb, _GEOM, detect_method=detect_method))
    return out


def _evaluate_chunk(items, horizons_s, method):
    from skycast.motion.folder import evaluate_pair

    return [evaluate_pair(prev, cur, tg, dt, horizons_s, _GEOM, method=method)
            for prev, cur, tg, dt in items]


def _sample_daytime(paths: list[str], max_side_px: int, n: int = 15) -> list[np.ndarray]:
    """Up to ``n`` readable daytime images spread over the sequence (for the sky circle)."""
    idx = np.unique(np.linspace(0, len(paths) - 1, min(len(paths), 3 * n)).round().astype(int))
    picked: list[np.ndarray] = []
    shape = None
    for i in idx:
        rgb = read_rgb(paths[int(i)], max_side_px=max_side_px)
        if rgb is None:
            continue
        if not is_daytime_sample(rgb):
            continue  # night
        if shape is None:
            shape = rgb.shape
        if rgb.shape == shape:
            picked.append(rgb)
    step = max(1, len(picked) // n)
    return picked[::step][:n]


def _is_grey(rgb: np.ndarray) -> bool:
    """Whether an RGB image has equal channels everywhere (a greyscale image in RGB)."""
    return bool(np.array_equal(rgb[..., 0], rgb[..., 1])
                and np.array_equal(rgb[..., 1], rgb[..., 2]))


def run_motion_folder(folder: str, pattern: str, horizons_min: list[float], *,
                      method: str | None = None, workers: int | None = None,
                      max_side_px: int = 640, map_px: int = 256,
                      detect_method: str | None = None, on_progress=None) -> dict:
    """The folder check (``skycast.motion.folder``); returns the CLI's JSON mapping.
    ``on_progress(stage, done, total)`` follows the image work (progress bars)."""
    from skycast.motion.folder import FORECAST_NOTE, SCORED_ON, estimate_geometry, score_sequence
    from skycast.motion.interface import DEFAULT_METHOD, get_method

    t0 = time.perf_counter()
    method = method or DEFAULT_METHOD
    get_method(method)  # unknown names fail before any work
    hz = sorted(float(h) for h in horizons_min)
    if not hz or hz[0] <= 0:
        raise BadInputError("--horizons", f"horizons must be positive minutes, got {horizons_min}")
    listing = list_timed_images(folder, pattern)
    imgs = listing.images
    paths = [im.path for im in imgs]
    times = np.array([im.time_s for im in imgs])
    cadence = float(np.median(np.diff(times))) if len(times) > 1 else np.nan
    if len(imgs) < 2:
        raise BadInputError(folder, f"{len(imgs)} image(s) match --time-pattern {pattern!r}: "
                            "motion needs a sequence of at least 2 timed images")
    sample = _sample_daytime(paths, max_side_px)
    if sample and all(_is_grey(s) for s in sample):
        raise BadInputError(paths[0], "greyscale images: cloud detection and motion need "
                            "colour (RGB) sky images")
    geom = estimate_geometry(sample, map_px=map_px)
    _ = geom.projector.pixel_coords, geom.projector.image_cells  # computed once, then shipped
    n_workers = max(1, int(workers or min(2, os.cpu_count() or 1)))
    chunk = max(1, int(np.ceil(len(paths) / (4 * n_workers))))
    parts = [paths[i: i + chunk] for i in range(0, len(paths), chunk)]
    horizons_s = [60.0 * h for h in hz]
    # spawned workers: forking a process whose OpenCV thread pool is running can deadlock
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(geom,)) as pool:
        frames = []
        for part in pool.map(_prepare_chunk, parts, [max_side_px] * len(parts),
                             [detect_method] * len(parts)):
            frames += part
            if on_progress is not None:
                on_progress("classifying images", len(frames), len(paths))
        n_unreadable = sum(f is None for f in frames)
        n_night = sum(f is not None and f.night for f in frames)
        ok = np.array([f is not None and not f.night for f in frames])
        gaps = int((np.diff(times) > 1.5 * cadence).sum()) if len(times) > 1 else 0
        items, issue_t, target_t = [], [], []
        for i in range(1, len(frames)):
            dt = times[i] - times[i - 1]
            if not (ok[i] and ok[i - 1] and dt <= 1.5 * cadence):
                continue
            tg, tt = [], []
            for h in horizons_s:
                j = int(np.argmin(np.abs(times - (times[i] + h))))
                hit = abs(times[j] - times[i] - h) <= 0.5 * cadence and ok[j]
                tg.append(frames[j] if hit else None)
                tt.append(times[j] if hit else np.nan)
            items.append((frames[i - 1], frames[i], tg, float(dt)))
            issue_t.append(times[i])
            target_t.append(tt)
        step = max(1, int(np.ceil(len(items) / (4 * n_workers))))
        chunks = [items[i: i + step] for i in range(0, len(items), step)]
        results = []
        for part in pool.map(_evaluate_chunk, chunks, [horizons_s] * len(chunks),
                             [method] * len(chunks)):
            results += part
            if on_progress is not None:
                on_progress("motion and advection", len(results), len(items))
    sc = score_sequence(results, np.array(issue_t, float),
                        np.array(target_t, float).reshape(-1, len(hz)),
                        [items[k][1].cloud_fraction for k in range(len(items))])
    cfs = [f.cloud_fraction for f in frames if f is not None and not f.night]
    speeds = [np.hypot(r.u_cells_s, r.v_cells_s) * 60.0 for r in results
              if np.isfinite(r.u_cells_s)]
    per_min = 60.0 / results[0].spacing_m if results else float("nan")
    two = [r for r in results if len(r.layers_ms) >= 2]
    layer_speeds = [[np.hypot(*r.layers_ms[k]) * per_min for r in two] for k in (0, 1)]
    return {
        "horizons_min": hz,
        "advected_agreement": sc["advected"],
        "persistence_agreement": sc["persistence"],
        "n_pairs": sc["n_pairs"],
        "mean_cloud_fraction": float(np.nanmean(cfs)) if cfs else float("nan"),
        "advection_only_agreement": sc["advection_only"],
        "blend_weight_mean": sc["weight_mean"],
        "share_issues_advected": sc["share_advected"],
        "n_qc_screened": sc["n_screened"],
        "forecast": FORECAST_NOTE,
        "scored_on": SCORED_ON,
        "method": method,
        "n_images": len(imgs),
        "n_unreadable": int(n_unreadable),
        "n_night": int(n_night),
        "n_gaps": gaps,
        "n_unmatched_names": listing.n_unmatched,
        "n_duplicate_times": listing.n_duplicate,
        "n_motion_pairs": len(results),
        "cadence_s": cadence,
        "median_motion_cells_per_min": float(np.median(speeds)) if speeds else float("nan"),
        "share_pairs_two_layers": len(two) / len(results) if results else float("nan"),
        "median_layer_speeds_cells_per_min": ([float(np.median(x)) for x in layer_speeds]
                                              if two else []),
        "sky_circle_px": [float(c) for c in geom.circle],
        "work_image_px": [int(geom.shape[1]), int(geom.shape[0])],
        "assumptions": geom.notes,
        "seconds": round(time.perf_counter() - t0, 1),
    }
