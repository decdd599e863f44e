"""Detection across sources: every geometry-free method x source, held out one source at a time.

Usage::

    python docs/detect_transfer.py [--data ../shared/data] [--twin-frames 40]
        [--out docs/figures/detect_transfer.json] [--methods ...] [--learned-multi]
        [--limit N] [--no-wahrsis] [--diagnostics] [--summary JSON]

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
separability and mode-gap limits, camera reference on / off) and the threshold of the fixed
baseline ``fixed_nrbr`` are chosen on two sources and scored on the third; within SWIMSEG
also on one date fold and scored on the other. A source counts in the choice as the mean of
its whole images and of its 3 x 3 tiles (:data:`TILES`: small views, many of one class, as
in a source of category patches), so a per-image split that only pays on scenes holding sky
and cloud together is not chosen; the row ``adaptive (held-out tuned, whole images)`` is the
former choice on whole images only, and ``<source>:tiles`` rows score the tiles.
The thin / thick rule (``thick_depth``, ``dark_ratio``: :data:`THICK_GRID`) is chosen on the
thin / thick accuracy of the sources with thickness labels other than the held-out one. The
all-sources choice (every source for the parameters, twin and SWIMCAT for thin / thick) is
scored as its own row (not held out). Also printed: the shares of clear / thin / thick of
each SWIMCAT category (B-pattern included) per method; the held-out accuracy of one fixed
threshold after a white-balance normalisation per folder (grey world, or the threshold
anchored on the folder's clearest sky: :func:`normalisation_scores`); and the cloud
fraction and thin share of the cloud of the real WAHRSIS frames (unlabelled; ``auto`` and
``hyta``). The last line printed is the JSON written to ``--out``; ``--summary JSON``
prints a finished run's tables again; ``--diagnostics`` prints only the per-image checks
behind the choices (:func:`diagnostics`: bimodality tests, camera thresholds, SWIMCAT
brightness) and the WAHRSIS frames, without the grid.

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
        "max_dip": (1.0,),  # 1: no valley test (0.5 was never chosen on any source)
        "max_camera_shift": (0.0, 0.10, 0.20),  # 0: no camera reference
        "min_mode_gap": (0.0, 0.10, 0.15, 0.20)}
THICK_GRID = tuple(itertools.product((0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0),
                                     (0.0, 0.7, 0.85, 1.0, 1.15, 1.3, 1.5)))
"""(thick_depth, dark_ratio) pairs of the thin / thick rule (dark_ratio 0: brightness off)."""
FIXED_GRID = tuple(np.round(np.arange(0.04, 0.32, 0.02), 2))
TILES = 3
"""Each tuning image is also cut into TILES x TILES tiles (those at least 90 % sky): a choice
is scored on a source as the mean of its whole images' and its tiles' accuracy, so it must
also be right for small views of one class (all sky or all cloud), which whole scenes seldom
are."""


def tiles(items, regs, lams, bris, n: int = TILES, min_sky: float = 0.9):
    """The n x n tiles (at least ``min_sky`` sky) of the subsampled items, as the four lists
    of :func:`_cache` (views of the arrays)."""
    out = ([], [], [], [])
    for it, r, lam, bri in zip(items, regs, lams, bris, strict=True):
        h, w = lam.shape
        hs, ws = h // n, w // n
        for a, b in itertools.product(range(n), range(n)):
            sl = (slice(a * hs, (a + 1) * hs), slice(b * ws, (b + 1) * ws))
            if hs < 8 or ws < 8 or r.sky[sl].mean() < min_sky:
                continue
            out[0].append(Item(it.source, f"{it.name}:t{a}{b}", it.image[sl], it.truth[sl],
                               it.group, it.label))
            out[1].append(type(r)(r.sky[sl], r.sun[sl], r.kind))
            out[2].append(lam[sl])
            out[3].append(bri[sl])
    return out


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
    for src in [*SOURCES, *(f"{s}:tiles" for s in SOURCES)]:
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
        a, f, k = per[name if name.endswith(":tiles") else name.split(":")[0]]
        res["adaptive"][name] = [summary(x[idx].sum(axis=0))["pixel_accuracy"] for x in a]
        res["fixed"][name] = [summary(x[idx].sum(axis=0))["pixel_accuracy"] for x in f]
        res["thick"][name] = [summary(x[idx].sum(axis=0)).get("thin_thick_accuracy")
                              for x in k]
    res["grid"] = grid
    return res


def choose(scores: dict, train: list[str], grid):
    """The grid point of the best mean score over ``train``, each source counted as the mean
    of its whole images and its tiles (:data:`TILES`) where the tiles were scored."""
    m = np.mean([np.mean([scores[n], scores[f"{n}:tiles"]], axis=0)
                 if f"{n}:tiles" in scores else scores[n] for n in train], axis=0)
    return grid[int(np.argmax(m))], float(np.max(m))


def choose_thick(scores: dict, train: list[str]) -> float:
    rows = [scores[n] for n in train if scores[n][0] is not None]
    if not rows:
        return (1.0, 0.0)
    return THICK_GRID[int(np.argmax(np.mean(np.asarray(rows, float), axis=0)))]


def run_method(method, items, regs, options=None, shares=None):
    """Confusion and seconds per image of ``method`` on full images; with a dict ``shares``,
    also the shares of clear / thin / thick / 255 among the sky pixels of each patch category
    (``Item.label``: SWIMCAT's categories, B-pattern included) under ``shares[method]``."""
    c = np.zeros((4, 4), np.int64)
    t0 = time.perf_counter()
    cls = classify_folder([it.image for it in items], method, regions=regs, options=options)
    secs = (time.perf_counter() - t0) / max(1, len(items))
    counts: dict = {}
    for it, k, r in zip(items, cls, regs, strict=True):
        c += confusion4(it.truth, k)
        if it.label is not None:
            v = k[r.sky]
            counts.setdefault(it.label, np.zeros(4, np.int64))
            counts[it.label] += [np.count_nonzero(v == x) for x in (0, 1, 2, NOT_SKY)]
    if shares is not None and counts:
        shares[method] = {lab: [round(float(x), 3) for x in n / max(1, n.sum())]
                          for lab, n in sorted(counts.items())}
    return c, secs


NORMALISATIONS = ("none", "grey_world_folder", "clear_anchor_folder")
NORM_GRID = tuple(np.round(np.arange(-0.30, 0.31, 0.02), 2))


def normalisation_scores(cache) -> dict:
    """Held-out pixel accuracy of one fixed threshold after each white-balance normalisation
    (:data:`NORMALISATIONS`; thresholds :data:`NORM_GRID`, chosen on the other two sources):
    ``none`` (B - R) / (B + R) as it is; ``grey_world_folder`` B scaled by mean R / mean B over
    the sky pixels of the source's images (grey world per camera, so R and B balance over
    the folder); ``clear_anchor_folder`` the threshold set relative to the folder's clear sky
    (the 95th percentile of its pooled ratio). Subsampled pixels as in the grid search."""
    acc = {}
    for src in SOURCES:
        c = cache[src]
        sky = [r.sky for r in c["regs"]]
        red = np.concatenate([it.image[..., 0][k].ravel() for it, k in zip(c["items"], sky,
                                                                           strict=True)])
        blue = np.concatenate([it.image[..., 2][k].ravel() for it, k in zip(c["items"], sky,
                                                                            strict=True)])
        gain = float(red.astype(np.float64).mean() / max(1.0, blue.astype(np.float64).mean()))
        q95 = float(np.percentile(np.concatenate([lam[k] for lam, k in zip(c["lams"], sky,
                                                                           strict=True)]), 95))
        for norm in NORMALISATIONS:
            lams = c["lams"]
            if norm == "grey_world_folder":
                lams = []
                for it in c["items"]:
                    x = it.image[..., :3].astype(np.float32)
                    r, b = x[..., 0] + 1.0, x[..., 2] * gain + 1.0
                    lams.append((b - r) / (b + r))
            off = q95 if norm == "clear_anchor_folder" else 0.0
            acc[(src, norm)] = np.array([summary(_fixed_conf(c["items"], c["regs"], lams,
                                                             t + off))["pixel_accuracy"]
                                         for t in NORM_GRID])
    out = {}
    for norm in NORMALISATIONS:
        for held in SOURCES:
            train = [s for s in SOURCES if s != held]
            k = int(np.argmax(np.mean([acc[(s, norm)] for s in train], axis=0)))
            out.setdefault(norm, {})[held] = {"threshold": float(NORM_GRID[k]),
                                              "held_out": float(acc[(held, norm)][k]),
                                              "best_on_it": float(acc[(held, norm)].max())}
            print(f"white balance {norm:20s} {held:8s} threshold {NORM_GRID[k]:+.2f}  held out "
                  f"{acc[(held, norm)][k]:.3f}  (best on it {acc[(held, norm)].max():.3f})",
                  flush=True)
    return out


def gmm2_ashman_d(values, threshold, *, iters: int = 60) -> float:
    """Ashman's D of a two-Gaussian fit (EM on a 256-bin histogram, started from the split at
    ``threshold``): ``sqrt(2) |m1 - m2| / sqrt(s1^2 + s2^2)``; D > 2 is the usual limit for two
    separated modes (Ashman, Bird and Zepf 1994, AJ 108, 2348)."""
    h, e = np.histogram(np.clip(values, -0.3, 0.6), bins=256, range=(-0.3, 0.6))
    c = 0.5 * (e[1:] + e[:-1])
    p = h / max(1, h.sum())
    lo = c < threshold
    w = np.array([p[lo].sum(), p[~lo].sum()])
    if w.min() <= 0:
        return 0.0
    m = np.array([(p[lo] * c[lo]).sum() / w[0], (p[~lo] * c[~lo]).sum() / w[1]])
    sd = np.sqrt(np.array([(p[lo] * (c[lo] - m[0]) ** 2).sum() / w[0],
                           (p[~lo] * (c[~lo] - m[1]) ** 2).sum() / w[1]]))
    sd = np.maximum(sd, (e[1] - e[0]) / 2)
    for _ in range(iters):
        g = w[:, None] / sd[:, None] * np.exp(-0.5 * ((c[None] - m[:, None]) / sd[:, None]) ** 2)
        rp = g / np.maximum(g.sum(0), 1e-300) * p
        w = rp.sum(1)
        if w.min() < 1e-6:
            break
        m = (rp * c).sum(1) / w
        sd = np.maximum(np.sqrt((rp * (c - m[:, None]) ** 2).sum(1) / w), (e[1] - e[0]) / 2)
    return float(np.sqrt(2) * abs(m[1] - m[0]) / np.sqrt(sd[0] ** 2 + sd[1] ** 2))


BIMODALITY_TESTS = {
    "never (fixed 0.18)": lambda st: False,
    "always (Otsu on every image)": lambda st: st["finite"],
    "separability >= 0.7": lambda st: st["eta"] >= 0.7 and st["side"] >= 0.05,
    "Ashman D >= 2": lambda st: st["D"] >= 2 and st["side"] >= 0.05,
    "separability >= 0.7, gap >= 0.10": lambda st: (st["eta"] >= 0.7 and st["side"] >= 0.05
                                                    and st["gap"] >= 0.10),
    "separability >= 0.7, gap >= 0.15": lambda st: (st["eta"] >= 0.7 and st["side"] >= 0.05
                                                    and st["gap"] >= 0.15),
    "separability >= 0.7, gap >= 0.20": lambda st: (st["eta"] >= 0.7 and st["side"] >= 0.05
                                                    and st["gap"] >= 0.20),
}
"""Tests of whether an image is split at its own Otsu threshold (else the fixed 0.18)."""


def diagnostics(cache) -> dict:
    """Per-image checks behind the choices (subsampled pixels, no grid): for each source and
    bimodality test of :data:`BIMODALITY_TESTS`, the share of images split at their own Otsu
    threshold and the pixel accuracy (split images at Otsu's, the others at 0.18), with the
    largest per-image gain of a split; Ashman's D per SWIMCAT category; the camera threshold
    of each source under the clear-level rule and the former pooled rule; and the brightness
    of SWIMCAT's cloud categories over the camera's clear sky."""
    from skycast.detect.adaptive import reference_sample

    out: dict = {}
    for src in SOURCES:
        c = cache[src]
        stats = []
        for it, r, lam in zip(c["items"], c["regs"], c["lams"], strict=True):
            ok = r.sky & np.isfinite(lam)
            vals = lam[ok & ~r.sun]
            t, eta = otsu_threshold(vals)
            fin = bool(np.isfinite(t))
            side, gap = split_stats(vals, t) if fin else (0.0, 0.0)
            confs = {}
            for name, th in (("fixed", 0.18), ("otsu", t if fin else 0.18)):
                cls = np.full(lam.shape, NOT_SKY, np.uint8)
                cls[ok] = np.where(lam[ok] < th, 2, 0)
                cls[r.sun & ok] = 0
                confs[name] = confusion4(it.truth, cls)
            stats.append({"finite": fin, "eta": eta, "side": side, "gap": gap,
                          "D": gmm2_ashman_d(vals, t) if fin else 0.0, "label": it.label,
                          **confs})
        for name, test in BIMODALITY_TESTS.items():
            split = [bool(test(st)) for st in stats]
            conf = sum(st["otsu"] if s else st["fixed"] for st, s in zip(stats, split,
                                                                          strict=True))
            gains = [summary(st["otsu"])["pixel_accuracy"] - summary(st["fixed"])["pixel_accuracy"]
                     for st, s in zip(stats, split, strict=True)
                     if s and st["fixed"].sum() > 0]  # B-pattern patches: nothing labelled
            row = {"split_share": round(float(np.mean(split)), 3),
                   "pixel_accuracy": round(summary(conf)["pixel_accuracy"], 3),
                   "largest_gain": round(float(max(gains)), 3) if gains else None}
            out.setdefault("bimodality", {}).setdefault(src, {})[name] = row
            print(f"bimodality {src:8s} {name:34s} split {row['split_share']:.3f}  acc "
                  f"{row['pixel_accuracy']:.3f}  largest gain {row['largest_gain']}", flush=True)
        smp = [reference_sample(it.image, r.sky & ~r.sun, n=5000, with_brightness=True)
               for it, r in zip(c["items"], c["regs"], strict=True)]
        now, former = camera_reference(smp), camera_reference(smp, clear_fraction=0.0)
        out.setdefault("camera_threshold", {})[src] = {
            "now": round(now.threshold, 3), "former": round(former.threshold, 3),
            "pooled_split": round(float(now.pooled_threshold), 3),
            "clear_level": round(float(now.clear_level), 3)}
        print(f"camera threshold {src:8s} now {now.threshold:.3f}  former {former.threshold:.3f}"
              f"  pooled split {now.pooled_threshold:.3f}  clear level {now.clear_level:.3f}",
              flush=True)
        if src == "swimcat":
            for lab in sorted({st["label"] for st in stats}):
                d = [st["D"] for st in stats if st["label"] == lab]
                q = np.percentile(d, [10, 50, 90]).round(2).tolist()
                out.setdefault("ashman_d", {})[lab] = q
                print(f"Ashman D swimcat {lab:14s} p10/p50/p90 {q}", flush=True)
            for lab in ("A-sky", "B-pattern", "C-thick-dark", "D-thick-white", "E-veil"):
                b = [float(np.median(bri[r.sky])) / now.clear_brightness
                     for it, r, bri in zip(c["items"], c["regs"], c["bris"], strict=True)
                     if it.label == lab]
                q = np.percentile(b, [10, 50, 90]).round(2).tolist()
                out.setdefault("brightness_over_clear", {})[lab] = q
                print(f"brightness / camera clear sky swimcat {lab:14s} p10/p50/p90 {q}",
                      flush=True)
    return out


def twin_camera_folders(n_cameras: int = 8, per_camera: int = 6, *, seed: int = 78,
                        size_px: int = 320) -> list[list[Item]]:
    """Folders of one twin camera each: ``n_cameras`` camera responses
    (:func:`skycast.twin.tone.random_tone`, one JPEG quality each), ``per_camera`` random
    scenes and times through each (whole fisheye frames, three-class truth). Unlike the
    ``twin`` source (every frame its own camera) a folder here is what ``detect-folder``
    assumes: many images of one camera."""
    from skycast.detect.training import random_daytime, random_twin_scene, render_display_frame
    from skycast.twin.tone import random_tone

    rng = np.random.default_rng([seed, 11])
    folders = []
    for cam in range(n_cameras):
        tone, q = random_tone(rng), int(rng.integers(60, 96))
        items: list[Item] = []
        while len(items) < per_camera:
            sc = random_twin_scene(rng, size_px=size_px)
            t, _ = random_daytime(rng, 2021)
            if t is None:
                continue
            img, cls = render_display_frame(sc, t, rng, tone=tone, jpeg_quality=q)
            if (cls != NOT_SKY).sum() >= 100:
                items.append(Item("twin_cameras", f"cam{cam}-{len(items)}", img, cls,
                                  f"cam{cam}"))
        folders.append(items)
    return folders


TWIN_CAMERA_ROWS = (("adaptive (shipped)", "adaptive", {}),
                    ("adaptive, no camera reference", "adaptive", {"max_camera_shift": 0.0}),
                    ("adaptive_former", "adaptive", None),
                    ("hyta", "hyta", {}), ("rbr", "rbr", {}))


def twin_cameras(folders) -> dict:
    """Pixel accuracy and thin / thick of the rows of :data:`TWIN_CAMERA_ROWS` and of fixed
    (B-R)/(B+R) thresholds 0.18 / 0.20 on :func:`twin_camera_folders`, each folder
    classified on its own (its own camera reference), and per camera the camera threshold."""
    out = {}
    flat = [it for f in folders for it in f]
    regs = {id(it): folder_region(it.image) for it in flat}
    for label, method, opts in TWIN_CAMERA_ROWS:
        opts = FORMER if opts is None else opts
        c = np.zeros((4, 4), np.int64)
        for f in folders:
            cls = classify_folder([it.image for it in f], method,
                                  regions=[regs[id(it)] for it in f], options=opts)
            for it, k in zip(f, cls, strict=True):
                c += confusion4(it.truth, k)
        out[label] = summary(c)
    for t in (0.18, 0.20):
        lams = [nrbr(it.image) for it in flat]
        out[f"fixed_nrbr {t:.2f}"] = summary(_fixed_conf(flat, [regs[id(it)] for it in flat],
                                                         lams, t))
    for label, r in out.items():
        print(f"twin cameras {label:32s} acc {r['pixel_accuracy']:.3f}  thin/thick "
              f"{r.get('thin_thick_accuracy', float('nan')):.3f}", flush=True)
    from skycast.detect.interface import folder_options

    th = []
    for f in folders:
        ref = folder_options("adaptive", [it.image for it in f],
                             [regs[id(it)].sky & ~regs[id(it)].sun for it in f])[0]["reference"]
        th.append(round(ref.threshold, 3))
    out["camera_thresholds"] = th
    print(f"twin cameras camera thresholds {th}", flush=True)
    return out


FORMER = {"clear_fraction": 0.0, "dark_ratio": 1.0}
"""The options that give ``adaptive`` its former shipped rule (the camera threshold the
bounded pooled split, cloud thick where darker than the clear sky)."""
WAHRSIS_METHODS = (("auto", "auto", {}), ("adaptive_former", "adaptive", FORMER),
                   ("hyta", "hyta", {}))


def wahrsis(data: Path, methods=WAHRSIS_METHODS) -> list[dict]:
    """Cloud fraction and thin share of the cloud of the real WAHRSIS frames (unlabelled), each
    camera's three exposures one folder, classified as ``detect-folder`` does."""
    from skycast.detect.interface import cloud_fraction, folder_options
    from skycast.storage.folder_images import read_rgb8

    out = []
    for cam in ("wahrsis3", "wahrsis4"):
        paths = sorted((data / "wahrsis-stereo" / cam).glob("*.jpg"))
        if not paths:
            continue
        ims = [read_rgb8(p)[0] for p in paths]
        regs = [folder_region(im) for im in ims]
        for label, opts in (("now", {}), ("former", FORMER)):
            ref = folder_options("adaptive", ims, [r.sky & ~r.sun for r in regs],
                                 **opts)[0]["reference"]
            out.append({"camera": cam, "camera_threshold": label,
                        "threshold": round(ref.threshold, 3)})
            print(f"wahrsis {cam} camera threshold {label:6s} {ref.threshold:.3f}", flush=True)
        for m, method, opts in methods:
            for p, cls in zip(paths, classify_folder(ims, method, regions=regs, options=opts),
                              strict=True):
                f = cloud_fraction(cls)
                row = {"camera": cam, "frame": p.stem.rsplit("-", 1)[-1], "method": m,
                       "cloud_fraction": round(float(f["total"]), 3),
                       "thin_share": round(float(f["thin"] / f["total"]), 3)
                       if f["total"] > 0 else None}
                out.append(row)
                print(f"wahrsis {cam} {row['frame']:5s} {m:10s} cloud {row['cloud_fraction']:.3f}"
                      f"  thin share of cloud {row['thin_share']}", flush=True)
    return out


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
    for name, per in r.get("category_shares", {}).items():
        for m, d in per.items():
            for lab, v in d.items():
                print(f"{name:14s} {m:32s} {lab:14s} clear/thin/thick/255 {v}")
    for norm, per in r.get("white_balance", {}).items():
        for held, v in per.items():
            print(f"white balance {norm:20s} {held:8s} threshold {v['threshold']:+.2f}  held out "
                  f"{v['held_out']:.3f}  (best on it {v['best_on_it']:.3f})")
    for w in r.get("wahrsis", []):
        if "camera_threshold" in w:
            print(f"wahrsis {w['camera']} camera threshold {w['camera_threshold']:6s} "
                  f"{w['threshold']:.3f}")
            continue
        print(f"wahrsis {w['camera']} {w['frame']:5s} {w['method']:10s} cloud "
              f"{w['cloud_fraction']:.3f}  thin share of cloud {w['thin_share']}")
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
    ap.add_argument("--no-wahrsis", dest="wahrsis", action="store_false",
                    help="leave out the WAHRSIS frames' cloud fraction and thin share")
    ap.add_argument("--diagnostics", action="store_true",
                    help="only the per-image checks behind the choices (bimodality tests, "
                    "camera thresholds, SWIMCAT brightness) and the WAHRSIS frames; no grid")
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
        t_items, t_regs, t_lams, t_bris = tiles(s_items, s_regs, s_lams, s_bris)
        cache[f"{s}:tiles"] = {"items": t_items, "regs": t_regs, "lams": t_lams,
                               "bris": t_bris}
    if a.diagnostics:
        diag = diagnostics(cache)
        diag["twin_cameras"] = twin_cameras(twin_camera_folders())
        diag["wahrsis"] = wahrsis(Path(a.data)) if a.wahrsis else []
        print(json.dumps(diag, default=float))
        return 0
    days = sorted({it.group for it in data["swimseg"]})
    fold = {d: k % 2 for k, d in enumerate(days)}
    parts = {s: list(range(len(data[s]))) for s in SOURCES}
    parts.update({f"{s}:tiles": list(range(len(cache[f"{s}:tiles"]["items"])))
                  for s in SOURCES})
    for f in (0, 1):
        parts[f"swimseg:fold{f}"] = [i for i, it in enumerate(data["swimseg"])
                                     if fold[it.group] == f]
    sc = tune(parts, cache)
    grid = sc["grid"]
    # held-out choices
    held = {}
    whole = {k: {n: v for n, v in d.items() if not n.endswith(":tiles")}
             for k, d in sc.items() if k != "grid"}
    for s in SOURCES:
        train = [t for t in SOURCES if t != s]
        p, _ = choose(sc["adaptive"], train, grid)
        pw, _ = choose(whole["adaptive"], train, grid)
        ft, _ = choose(sc["fixed"], train, list(FIXED_GRID))
        thick = choose_thick(sc["thick"], [t for t in train if t != "swimseg"])
        held[s] = {"adaptive_params": p, "adaptive_params_whole": pw, "thick": thick,
                   "fixed_threshold": float(ft)}
        held[f"{s}:tiles"] = held[s]
    for f in (0, 1):
        tr, te = f"swimseg:fold{1 - f}", f"swimseg:fold{f}"
        p, _ = choose(sc["adaptive"], [tr], grid)
        ft, _ = choose(sc["fixed"], [tr], list(FIXED_GRID))
        held[te] = {"adaptive_params": p, "adaptive_params_whole": p, "thick": (1.0, 0.0),
                    "fixed_threshold": float(ft)}
    allp, _ = choose(sc["adaptive"], list(SOURCES), grid)
    all_thick = choose_thick(sc["thick"], [t for t in SOURCES if t != "swimseg"])
    multi = train_held_out_models(cache) if a.learned_multi else {}
    table = []
    category_shares: dict = {}
    for name, idx in parts.items():
        tiled = name.endswith(":tiles")
        src = name if tiled else name.split(":")[0]
        items = [cache[src]["items"][i] for i in idx]
        regs = [cache[src]["regs"][i] for i in idx]
        lams = [cache[src]["lams"][i] for i in idx]
        bris = [cache[src]["bris"][i] for i in idx]
        h = held[name]
        rows = {"fixed_nrbr (held-out tuned)": _fixed_conf(items, regs, lams,
                                                          h["fixed_threshold"]),
                "adaptive (held-out tuned, whole images)": _adaptive_conf(
                    items, regs, lams, bris, h["adaptive_params_whole"], h["thick"]),
                "adaptive (held-out tuned)": _adaptive_conf(items, regs, lams, bris,
                                                            h["adaptive_params"],
                                                            h["thick"]),
                "adaptive (all-sources choice)": _adaptive_conf(items, regs, lams, bris, allp,
                                                                all_thick)}
        secs = {}
        if not tiled:
            f_items = [cache[src]["full_items"][i] for i in idx]
            f_regs = [cache[src]["full_regs"][i] for i in idx]
            shares = category_shares.setdefault(name, {})
            for m in filter(None, a.methods.split(",")):
                rows[m], secs[m] = run_method(m, f_items, f_regs, method_options(m),
                                              shares=shares)
            if "adaptive" in a.methods.split(","):
                m = "adaptive_former"
                rows[m], secs[m] = run_method("adaptive", f_items, f_regs, FORMER)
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
    for name, per in category_shares.items():
        for m, d in per.items():
            for lab, v in d.items():
                print(f"{name:14s} {m:28s} {lab:14s} clear/thin/thick/255 {v}", flush=True)
    norm = normalisation_scores(cache)
    wah = wahrsis(Path(a.data)) if a.wahrsis else []
    res = {"held_out_choices": held, "all_sources_choice": allp,
           "all_sources_thick": all_thick, "table": table,
           "category_shares": category_shares, "wahrsis": wah, "tiles": TILES,
           "white_balance": norm,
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
