"""Detection across sources: every geometry-free method x source, held out one source at a time.

Usage::

    python docs/detect_transfer.py [--data ../shared/data] [--twin-frames 40]
        [--out docs/figures/detect_transfer.json] [--methods ...] [--learned-multi]
        [--limit N] [--summary JSON]

Sources (truth codes of :mod:`skycast.detect.transfer`):

- ``twin``: randomised twin frames (``skycast.detect.training.twin_frames``, seed 77: scenes and
  8-bit camera responses the shipped models were not trained on), whole fisheye frames with
  three-class truth;
- ``swimseg``: the 150 SWIMSEG patches with binary masks (cloud of unknown thickness), also
  split by capture date into two folds (alternate days);
- ``swimcat``: the 784 SWIMCAT patches, every pixel labelled by its category (A-sky clear,
  E-veil thin, C/D thick; B-pattern, patterned cloud with sky between, is not scored).

Each source is classified as ``skycast detect-folder`` classifies a folder
(:func:`skycast.detect.transfer.classify_folder`: sky region without rim shrink, the sun's pixels
clear, the camera reference from the source's own images). Pixel accuracy counts a labelled
pixel given 255 as an error. The grid search and the two held-out-tuned rows run on every
k-th pixel of each image (k = ceil(longest side / 150): 3 for the twin's 320 px frames, 4 for
SWIMSEG's 600 px patches, 1 for SWIMCAT); the method rows on the full images.

Tuning, held out: the parameters of ``adaptive`` (fixed threshold, bimodality test with its
separability, valley and mode-gap limits, camera reference on / off) and the threshold of the fixed baseline ``fixed_nrbr`` are chosen on two
sources and scored on the third; within SWIMSEG also on one date fold and scored on the other.
The thin / thick rule (``thick_depth``, ``dark_ratio``: :data:`THICK_GRID`) is chosen on the
thin / thick accuracy of the sources with thickness labels other than the held-out one. The
all-sources choice (every source for the parameters, twin and SWIMCAT for thin / thick) is
scored as its own row (not held out). The last line printed is the JSON written to
``--out``; ``--summary JSON`` prints a finished run's tables again.

SWIMSEG / SWIMCAT: Dev, Lee and Winkler (2015, 2017), CC BY-NC 4.0 (read in place, never
copied; no model trained on them is written here unless ``--learned-multi``, which keeps it
in memory).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skycast.detect import NOT_SKY  # noqa: E402
from skycast.detect.adaptive import (  # noqa: E402
    ADAPTIVE_DEFAULTS,
    camera_reference,
    dark_threshold,
    histogram_dip,
    is_bimodal,
    otsu_threshold,
    split_stats,
    thick_threshold,
)
from skycast.detect.features import nrbr  # noqa: E402
from skycast.detect.transfer import (  # noqa: E402
    CLOUD_ANY,
    Item,
    classify_folder,
    confusion4,
    folder_region,
    summary,
    swimcat_truth,
)

SOURCES = ("twin", "swimseg", "swimcat")
GRID = {"default": (0.15, 0.18, 0.21, 0.24),
        "min_separability": (0.6, 0.7, 0.8, 9.0),  # 9: never bimodal (camera threshold only)
        "max_dip": (0.5, 1.0),  # 1: no valley test
        "max_camera_shift": (0.0, 0.10, 0.20),  # 0: no camera reference
        "min_mode_gap": (0.0, 0.10, 0.15, 0.20)}
THICK_GRID = tuple(itertools.product((0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0),
                                     (0.0, 0.7, 0.85, 1.0)))
"""(thick_depth, dark_ratio) pairs of the thin / thick rule (dark_ratio 0: brightness off)."""
FIXED_GRID = tuple(np.round(np.arange(0.04, 0.32, 0.02), 2))


def load(data: Path, twin_frames: int) -> dict[str, list[Item]]:
    from skycast.detect.training import twin_frames as frames
    from skycast.storage.labels import read_swimcat, read_swimseg

    out: dict[str, list[Item]] = {s: [] for s in SOURCES}
    for k, (img, cls, _info) in enumerate(frames(twin_frames, seed=77, size_px=320)):
        out["twin"].append(Item("twin", f"frame{k}", img, cls, f"frame{k}"))
    for it in read_swimseg(data / "cloud-labels" / "swimseg"):
        t = np.where(it.mask == 1, CLOUD_ANY, np.where(it.mask == 0, 0, NOT_SKY)).astype(np.uint8)
        out["swimseg"].append(Item("swimseg", it.name, it.image, t, it.day))
    for it in read_swimcat(data / "cloud-labels" / "swimcat"):
        out["swimcat"].append(Item("swimcat", it.name, it.image,
                                   swimcat_truth(it.label, it.image.shape[:2]), it.day, it.label))
    return out


def _cache(items):
    """Regions and ratio images of the items, every k-th pixel (k = ceil(longest side / 150))
    (the grid search's copy; the method table runs on the full images)."""
    regs = [folder_region(it.image) for it in items]
    lams = [nrbr(it.image) for it in items]
    small_items, small_regs, small_lams = [], [], []
    small_bris = []
    for it, r, lam in zip(items, regs, lams, strict=True):
        k = max(1, -(-max(lam.shape) // 150))
        small_items.append(Item(it.source, it.name, it.image[::k, ::k], it.truth[::k, ::k],
                                it.group, it.label))
        small_regs.append(type(r)(r.sky[::k, ::k], r.sun[::k, ::k], r.kind))
        small_lams.append(lam[::k, ::k])
        small_bris.append(it.image[::k, ::k, :3].astype(np.float32).mean(axis=2))
    return regs, small_items, small_regs, small_lams, small_bris


_STATS: dict = {}
_CONF: dict = {}
"""Per-image confusions by (image, threshold, thin / thick rule, camera levels): most grid
points give an image the same thresholds."""


def _image_stats(lam, bri, ok, sun):
    """Otsu threshold, separability, valley depth, reference sample (ratio, brightness),
    smaller side's share and mode gap of one image (independent of the grid)."""
    key = id(lam)
    if key not in _STATS:
        vals = lam[ok & ~sun]
        b = bri[ok & ~sun]
        t, eta = otsu_threshold(vals)
        dip = histogram_dip(vals, t) if np.isfinite(t) else 1.0
        side, gap = split_stats(vals, t) if np.isfinite(t) else (0.0, 0.0)
        _STATS[key] = (t, eta, dip, np.column_stack([vals[::7], b[::7]]), side, gap)
    return _STATS[key]


def _adaptive_conf(items, regs, lams, bris, p, thick, *, per_item=False):
    """Confusion of ``adaptive`` with parameters ``p`` and thin / thick rule ``thick`` =
    (thick_depth, dark_ratio) (the same rule as :func:`skycast.detect.adaptive.classify_ratio`,
    with each image's Otsu statistics cached)."""
    thick_depth, dark_ratio = thick
    ok = [r.sky & np.isfinite(lam) for r, lam in zip(regs, lams, strict=True)]
    stats = [_image_stats(lam, b, o, r.sun)
             for lam, b, o, r in zip(lams, bris, ok, regs, strict=True)]
    ref = camera_reference([st[3] for st in stats], default=p["default"],
                           max_camera_shift=p["max_camera_shift"])
    cs = []
    for it, lam, bri, o, r, (t_o, eta, dip, _, side, gap) in zip(items, lams, bris, ok, regs,
                                                                  stats, strict=True):
        bimodal = np.isfinite(t_o) and is_bimodal(
            eta, dip, side, gap, min_separability=p["min_separability"], max_dip=p["max_dip"],
            min_class_fraction=ADAPTIVE_DEFAULTS["min_class_fraction"],
            min_mode_gap=p["min_mode_gap"])
        t = t_o if bimodal else ref.threshold
        key = (id(lam), float(t), thick, ref.clear_level, ref.clear_brightness)
        if key in _CONF:
            cs.append(_CONF[key])
            continue
        t_thick = thick_threshold(lam[o & ~r.sun], t, thick_depth=thick_depth,
                                  clear_level=ref.clear_level)
        cls = np.full(lam.shape, NOT_SKY, np.uint8)
        v = lam[o]
        is_thick = v < t_thick
        if dark_ratio > 0:
            b_dark = dark_threshold(bri[o & ~r.sun], lam[o & ~r.sun], t, dark_ratio=dark_ratio,
                                    clear_brightness=ref.clear_brightness)
            if b_dark is not None:
                is_thick |= bri[o] < b_dark
        cls[o] = np.where(v < t, np.where(is_thick, 2, 1), 0)
        cls[r.sun & o] = 0
        _CONF[key] = confusion4(it.truth, cls)
        cs.append(_CONF[key])
    return np.stack(cs) if per_item else np.sum(cs, axis=0)


def _fixed_conf(items, regs, lams, t, *, per_item=False):
    cs = []
    for it, lam, r in zip(items, lams, regs, strict=True):
        cls = np.full(lam.shape, NOT_SKY, np.uint8)
        cls[r.sky] = np.where(lam[r.sky] < t, 2, 0)
        cls[r.sun & r.sky] = 0
        cs.append(confusion4(it.truth, cls))
    return np.stack(cs) if per_item else np.sum(cs, axis=0)


def tune(parts: dict, cache: dict) -> dict:
    """Grid scores of every part (pixel accuracy; thin/thick accuracy for the thick grid).

    Per-image confusions are computed once per source and grid point (the camera reference
    from all the source's images: it uses no labels) and summed over each part's images."""
    grid = [dict(zip(GRID, v, strict=True)) for v in itertools.product(*GRID.values())]
    per = {}
    for src in SOURCES:
        c = cache[src]
        a = np.stack([_adaptive_conf(c["items"], c["regs"], c["lams"], c["bris"], p,
                                     (1.0, 0.0), per_item=True) for p in grid])
        f = np.stack([_fixed_conf(c["items"], c["regs"], c["lams"], t, per_item=True)
                      for t in FIXED_GRID])
        best = grid[int(np.argmax([summary(x.sum(axis=0))["pixel_accuracy"] for x in a]))]
        k = np.stack([_adaptive_conf(c["items"], c["regs"], c["lams"], c["bris"], best, d,
                                     per_item=True) for d in THICK_GRID])
        per[src] = (a, f, k)
        print(f"tuned grid on {src}", flush=True)
    res = {"adaptive": {}, "fixed": {}, "thick": {}}
    for name, idx in parts.items():
        a, f, k = per[name.split(":")[0]]
        res["adaptive"][name] = [summary(x[idx].sum(axis=0))["pixel_accuracy"] for x in a]
        res["fixed"][name] = [summary(x[idx].sum(axis=0))["pixel_accuracy"] for x in f]
        res["thick"][name] = [summary(x[idx].sum(axis=0)).get("thin_thick_accuracy")
                              for x in k]
    res["grid"] = grid
    return res


def choose(scores: dict, train: list[str], grid):
    m = np.mean([scores[n] for n in train], axis=0)
    return grid[int(np.argmax(m))], float(np.max(m))


def choose_thick(scores: dict, train: list[str]) -> float:
    rows = [scores[n] for n in train if scores[n][0] is not None]
    if not rows:
        return (1.0, 0.0)
    return THICK_GRID[int(np.argmax(np.mean(np.asarray(rows, float), axis=0)))]


def run_method(method, items, regs, options=None):
    c = np.zeros((4, 4), np.int64)
    t0 = time.perf_counter()
    cls = classify_folder([it.image for it in items], method, regions=regs, options=options)
    for it, k in zip(items, cls, strict=True):
        c += confusion4(it.truth, k)
    return c, (time.perf_counter() - t0) / max(1, len(items))


def train_held_out_models(cache) -> dict:
    """One multi-source model per held-out source, trained on the other two (in memory)."""
    from skycast.detect.learned import LearnedModel
    from skycast.detect.training_multi import train_multi_source

    out = {}
    for s in SOURCES:
        train = {t: [(it.image, it.truth) for it in cache[t]["full_items"]]
                 for t in SOURCES if t != s}
        t0 = time.perf_counter()
        booster, meta = train_multi_source(train)
        out[s] = LearnedModel(booster, meta, f"held-out-{s}")
        print(f"learned_multi without {s}: {time.perf_counter() - t0:.0f} s", flush=True)
    return out


def print_summary(path: str) -> None:
    """The figures of a finished run (its JSON): per source and method, pixel accuracy (a
    labelled pixel given 255 an error) and, where the source labels thickness, thin / thick
    accuracy and the shares of truth-thin called thick and truth-thick called thin; then the
    all-sources choice's pixel accuracy from the grid scores (the tuned rows' subsampled
    pixels)."""
    r = json.loads(Path(path).read_text())
    print(f"{'source':14s} {'method':32s} {'acc':>6s} {'thin/thick':>10s} "
          f"{'thin->thick':>11s} {'thick->thin':>11s} {'s/image':>8s}")
    for row in r["table"]:
        def f(k, row=row):
            v = row.get(k)
            return "-" if v is None else f"{v:.3f}"
        sp = row.get("s_per_image")
        print(f"{row['source']:14s} {row['method']:32s} {row['pixel_accuracy']:6.3f} "
              f"{f('thin_thick_accuracy'):>10s} {f('thin_called_thick'):>11s} "
              f"{f('thick_called_thin'):>11s} {'-' if sp is None else f'{sp:.4f}':>8s}")
    grid = r["grid"]
    k = grid.index(r["all_sources_choice"])
    for name, scores in r["grid_scores"]["adaptive"].items():
        print(f"{name:14s} {'adaptive (all-sources choice, grid)':32s} {scores[k]:6.3f}")
    print(json.dumps({"all_sources_choice": r["all_sources_choice"],
                      "all_sources_thick": r.get("all_sources_thick"),
                      "held_out_choices": r["held_out_choices"]}))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--twin-frames", type=int, default=40)
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "detect_transfer.json"))
    ap.add_argument("--methods", default="rbr,hyta,learned,adaptive,auto")
    ap.add_argument("--limit", type=int, default=0,
                    help="at most this many items per source (a quick check; 0: all)")
    ap.add_argument("--learned-multi", action="store_true",
                    help="also train the multi-source model on two sources and score it on "
                    "the third (in memory only)")
    ap.add_argument("--summary", metavar="JSON",
                    help="print the figures of a finished run's JSON and stop")
    a = ap.parse_args(argv)
    if a.summary:
        print_summary(a.summary)
        return 0
    from skycast.tasks.detect import method_options

    t_start = time.perf_counter()
    data = load(Path(a.data), a.twin_frames)
    cache = {}
    for s, items in data.items():
        if a.limit:
            items = items[:: max(1, len(items) // a.limit)][: a.limit]
            data[s] = items
        regs, s_items, s_regs, s_lams, s_bris = _cache(items)
        cache[s] = {"items": s_items, "regs": s_regs, "lams": s_lams, "bris": s_bris,
                    "full_items": items, "full_regs": regs}
    days = sorted({it.group for it in data["swimseg"]})
    fold = {d: k % 2 for k, d in enumerate(days)}
    parts = {s: list(range(len(data[s]))) for s in SOURCES}
    for f in (0, 1):
        parts[f"swimseg:fold{f}"] = [i for i, it in enumerate(data["swimseg"])
                                     if fold[it.group] == f]
    sc = tune(parts, cache)
    grid = sc["grid"]
    # held-out choices
    held = {}
    for s in SOURCES:
        train = [t for t in SOURCES if t != s]
        p, _ = choose(sc["adaptive"], train, grid)
        ft, _ = choose(sc["fixed"], train, list(FIXED_GRID))
        thick = choose_thick(sc["thick"], [t for t in train if t != "swimseg"])
        held[s] = {"adaptive_params": p, "thick": thick, "fixed_threshold": float(ft)}
    for f in (0, 1):
        tr, te = f"swimseg:fold{1 - f}", f"swimseg:fold{f}"
        p, _ = choose(sc["adaptive"], [tr], grid)
        ft, _ = choose(sc["fixed"], [tr], list(FIXED_GRID))
        held[te] = {"adaptive_params": p, "thick": (1.0, 0.0), "fixed_threshold": float(ft)}
    allp, _ = choose(sc["adaptive"], list(SOURCES), grid)
    all_thick = choose_thick(sc["thick"], [t for t in SOURCES if t != "swimseg"])
    multi = train_held_out_models(cache) if a.learned_multi else {}
    table = []
    for name, idx in parts.items():
        src = name.split(":")[0]
        items = [cache[src]["items"][i] for i in idx]
        regs = [cache[src]["regs"][i] for i in idx]
        lams = [cache[src]["lams"][i] for i in idx]
        bris = [cache[src]["bris"][i] for i in idx]
        h = held[name]
        rows = {"fixed_nrbr (held-out tuned)": _fixed_conf(items, regs, lams,
                                                          h["fixed_threshold"]),
                "adaptive (held-out tuned)": _adaptive_conf(items, regs, lams, bris,
                                                            h["adaptive_params"],
                                                            h["thick"]),
                "adaptive (all-sources choice)": _adaptive_conf(items, regs, lams, bris, allp,
                                                                all_thick)}
        secs = {}
        f_items = [cache[src]["full_items"][i] for i in idx]
        f_regs = [cache[src]["full_regs"][i] for i in idx]
        for m in a.methods.split(","):
            rows[m], secs[m] = run_method(m, f_items, f_regs, method_options(m))
        if a.learned_multi and name in multi:
            rows["learned_multi (held-out source)"], secs["learned_multi (held-out source)"] = \
                run_method("learned", f_items, f_regs, {"model": multi[name]})
        for m, c in rows.items():
            r = {"source": name, "method": m, **summary(c), "confusion": c.tolist()}
            if m in secs:
                r["s_per_image"] = round(secs[m], 4)
            table.append(r)
            print(f"{name:14s} {m:28s} acc {r['pixel_accuracy']:.3f}  255 {r['not_sky_given']:.3f}"
                  f"  thin->thick {r.get('thin_called_thick', float('nan')):.2f}"
                  f"  thick->thin {r.get('thick_called_thin', float('nan')):.2f}"
                  f"  cloud->thin {r.get('cloud_called_thin', float('nan')):.2f}", flush=True)
    res = {"held_out_choices": held, "all_sources_choice": allp,
           "all_sources_thick": all_thick, "table": table,
           "grid_scores": {k: v for k, v in sc.items() if k != "grid"}, "grid": grid,
           "thick_grid": list(THICK_GRID), "fixed_grid": [float(x) for x in FIXED_GRID],
           "twin_frames": a.twin_frames, "seconds": round(time.perf_counter() - t_start, 1)}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1, default=float))
    print(json.dumps({"held_out_choices": held, "all_sources_choice": allp,
                      "all_sources_thick": all_thick}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
