"""A colour classifier trained on more than one source (twin, SWIMSEG, SWIMCAT).

Each source is a list of (8-bit image, truth codes) with the codes of
:mod:`skycast.detect.transfer`: 0 clear, 1 thin, 2 thick, 3 cloud of unknown thickness (binary
masks such as SWIMSEG's), 255 unlabelled. Cloud of unknown thickness is given the thickness
the ``adaptive`` rule gives it (:func:`skycast.detect.adaptive.thick_threshold`), so every
source trains the same three classes.
Pixels are drawn equally per source (``pixels_per_source``), spread over its images, at the
model's run resolution, with the features of :data:`MULTI_FEATURES` (colour and the
per-image relative features, which carry across exposures and colour responses).

Licence: a model trained on SWIMSEG or SWIMCAT (CC BY-NC 4.0, Dev, Lee and Winkler 2015,
2017) carries that licence (its sidecar says so) and is never part of the BSD package; train
it on demand with ``skycast detect-train --sources twin,swimseg,swimcat --data DIR``.

References
----------
Dev, S., Lee, Y. H. and Winkler, S. (2017). Color-based segmentation of sky/cloud images from
ground-based cameras. IEEE JSTARS 10, 231-242. doi:10.1109/JSTARS.2016.2558474
Ke, G. et al. (2017). LightGBM: a highly efficient gradient boosting decision tree. NeurIPS 30.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.detect import NOT_SKY, THICK, THIN
from skycast.detect.features import FEATURE_NAMES

__all__ = ["MULTI_FEATURES", "MULTI_RUN_PX", "NC_SOURCES", "source_samples",
           "train_multi_source"]

MULTI_FEATURES = ("rbr", "nrbr", "saturation", "bg", "rbr_local", "rbr_rel", "nrbr_hyta",
                  "nrbr_spread", "intensity_rel")
"""Features of the multi-source model (names of :data:`FEATURE_NAMES`)."""

MULTI_RUN_PX = 200
"""Run resolution of the multi-source model [px] (longest side)."""

NC_SOURCES = {"swimseg", "swimcat"}
"""Sources under CC BY-NC 4.0: a model trained on any of them is non-commercial."""

_CLOUD_ANY = 3


def _labels(image: np.ndarray, truth: np.ndarray, thick_depth: float) -> np.ndarray:
    """Truth codes with cloud of unknown thickness resolved by the adaptive rule."""
    t = np.asarray(truth)
    if not (t == _CLOUD_ANY).any():
        return t.astype(np.uint8)
    from skycast.detect.adaptive import detect_adaptive

    cls = detect_adaptive(image, sky=t != NOT_SKY, thick_depth=thick_depth)
    thick = cls == THICK
    out = t.astype(np.uint8).copy()
    out[(t == _CLOUD_ANY) & thick] = THICK
    out[(t == _CLOUD_ANY) & ~thick] = THIN
    return out


def source_samples(items: Sequence[tuple[np.ndarray, np.ndarray]], *, pixels: int,
                   seed: int = 0, run_px: int = MULTI_RUN_PX,
                   thick_depth: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Feature rows (n, len(MULTI_FEATURES)) and classes (n,) from one source's items,
    ``pixels`` in all, the same number from each image (module docstring)."""
    import cv2

    from skycast.detect.learned import features_at_run_resolution

    rng = np.random.default_rng([seed, 17])
    cols = [FEATURE_NAMES.index(f) for f in MULTI_FEATURES]
    per = max(1, pixels // max(1, len(items)))
    xs, ys = [], []
    for img, truth in items:
        lab = _labels(img, truth, thick_depth)
        f, sky = features_at_run_resolution(img, lab != NOT_SKY, run_px=run_px)
        if f.shape[:2] != lab.shape:
            lab = cv2.resize(lab, (f.shape[1], f.shape[0]), interpolation=cv2.INTER_NEAREST)
        ok = np.flatnonzero((sky & (lab != NOT_SKY) & np.isfinite(f).all(axis=2)).ravel())
        if ok.size == 0:
            continue
        sel = rng.choice(ok, size=min(ok.size, per), replace=False)
        xs.append(f.reshape(-1, f.shape[-1])[sel][:, cols])
        ys.append(lab.ravel()[sel])
    if not xs:
        return np.empty((0, len(cols)), np.float32), np.empty(0, np.uint8)
    return np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.uint8)


def train_multi_source(sources: dict[str, Sequence[tuple[np.ndarray, np.ndarray]]], *,
                       pixels_per_source: int = 60_000, rounds: int = 60, seed: int = 0,
                       run_px: int = MULTI_RUN_PX, thick_depth: float = 1.0,
                       params: dict | None = None):
    """Fit the multi-source model; returns ``(booster, meta)`` (the caller writes them with
    :func:`skycast.storage.models.write_model`).

    Parameters
    ----------
    sources : dict
        Source name -> list of (image, truth codes).
    pixels_per_source : int
        Training rows drawn from each source (equal weight per source).
    """
    import lightgbm

    from skycast import __version__
    from skycast.detect.training import TRAIN_PARAMS, train_booster

    xs, ys, counts = [], [], {}
    for name, items in sources.items():
        x, y = source_samples(items, pixels=pixels_per_source, seed=seed, run_px=run_px,
                              thick_depth=thick_depth)
        xs.append(x)
        ys.append(y)
        counts[name] = {"images": len(items), "rows": int(y.size),
                        "class_counts": np.bincount(y, minlength=3).tolist()}
    x, y = np.concatenate(xs), np.concatenate(ys)
    p = {**TRAIN_PARAMS, "num_threads": 1, "max_bin": 63, **(params or {})}
    booster = train_booster(x, y, params=p, rounds=rounds, features=MULTI_FEATURES)
    nc = sorted(NC_SOURCES & set(sources))
    licence = ("CC BY-NC 4.0 (trained on " + ", ".join(nc) + ": Dev, Lee and Winkler; "
               "non-commercial, attribution; not part of the BSD package)") if nc else \
        "generated by skycast (BSD-3-Clause)"
    meta = {"features": list(MULTI_FEATURES), "run_px": int(run_px), "kind": "colour",
            "classes": {"0": "clear", "1": "thin", "2": "thick"},
            "lightgbm_version": lightgbm.__version__, "skycast_version": __version__,
            "params": p, "rounds": int(rounds),
            "training": {"sources": counts, "pixels_per_source": int(pixels_per_source),
                         "seed": int(seed), "thick_depth": float(thick_depth),
                         "licence": licence},
            "licence": licence,
            "retrain": "skycast detect-train --sources " + ",".join(sources) +
                       " --data DIR --out MODEL.txt"}
    return booster, meta
