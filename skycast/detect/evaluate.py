"""Scores of cloud detections against truth: confusion matrices and accuracies.

- Three-class truth (the twin): :func:`confusion` counts truth class (rows 0 clear, 1 thin,
  2 thick) against detected class (columns); :func:`scores` gives the three-class accuracy,
  the binary accuracy (thin and thick both cloud) and the row-normalised confusion.
- Binary truth (labelled real images: 0 clear, 1 cloud): :func:`binary_scores` (accuracy,
  precision, recall, F1 of cloud), thin and thick detections both counting as cloud.

Pixels that are not sky in either raster (255), or outside ``mask``, are left out; detections
of 255 inside the truth's sky count as missed (``unclassified``).
"""

from __future__ import annotations

import numpy as np

from skycast.detect import NOT_SKY

__all__ = ["confusion", "scores", "binary_scores", "sun_distance_mask"]


def confusion(truth: np.ndarray, detected: np.ndarray, mask: np.ndarray | None = None
              ) -> np.ndarray:
    """(3, 3) int64 counts: rows truth 0/1/2, columns detected 0/1/2 (module docstring)."""
    t = np.asarray(truth).ravel()
    d = np.asarray(detected).ravel()
    ok = (t != NOT_SKY) & (d != NOT_SKY)
    if mask is not None:
        ok &= np.asarray(mask, bool).ravel()
    return np.bincount(t[ok].astype(np.int64) * 3 + d[ok], minlength=9)[:9].reshape(3, 3)


def scores(conf: np.ndarray) -> dict:
    """Three-class and binary accuracy [1] and the row-normalised confusion of counts."""
    c = np.asarray(conf, dtype=np.float64)
    n = c.sum()
    if n == 0:
        return {"n": 0, "accuracy": float("nan"), "binary_accuracy": float("nan"),
                "confusion": c.tolist()}
    binary = c[0, 0] + c[1:, 1:].sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        rows = c / c.sum(axis=1, keepdims=True)
    return {"n": int(n), "accuracy": float(np.trace(c) / n),
            "binary_accuracy": float(binary / n),
            "confusion": np.round(np.nan_to_num(rows, nan=0.0), 4).tolist(),
            "truth_fraction": np.round(c.sum(axis=1) / n, 4).tolist()}


def binary_scores(truth_cloud: np.ndarray, detected: np.ndarray,
                  mask: np.ndarray | None = None) -> dict:
    """Accuracy, precision, recall and F1 of cloud against binary labels (1 cloud, 0 clear,
    255 unlabelled); detections 1 and 2 are cloud, 255 leaves the pixel out."""
    t = np.asarray(truth_cloud).ravel()
    d = np.asarray(detected).ravel()
    ok = (t != NOT_SKY) & (d != NOT_SKY)
    if mask is not None:
        ok &= np.asarray(mask, bool).ravel()
    tc = t[ok] == 1
    dc = (d[ok] == 1) | (d[ok] == 2)
    tp = int(np.sum(tc & dc))
    fp = int(np.sum(~tc & dc))
    fn = int(np.sum(tc & ~dc))
    tn = int(np.sum(~tc & ~dc))
    n = tp + fp + fn + tn
    prec = tp / (tp + fp) if tp + fp else float("nan")
    rec = tp / (tp + fn) if tp + fn else float("nan")
    f1 = 2 * prec * rec / (prec + rec) if (tp + fp and tp + fn and prec + rec) else float("nan")
    return {"n": n, "accuracy": (tp + tn) / n if n else float("nan"), "precision": prec,
            "recall": rec, "f1": f1, "tp": tp, "fp": fp, "fn": fn, "tn": tn}


def sun_distance_mask(scattering_deg: np.ndarray, *, min_deg: float = 5.0) -> np.ndarray:
    """(h, w) bool: pixels at least ``min_deg`` from the sun (NaN: False)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(scattering_deg) >= min_deg
