"""Readers of labelled real sky images (cloud masks), for evaluating cloud detectors.

- SWIMSEG (Dev, Lee and Winkler 2017): ``images/NNNN.png`` RGB patches, ``GTmaps/NNNN_GT.png``
  binary masks (255 cloud, 0 sky), ``metadata.csv`` (Number, Date, Time, ...). Several patches
  share one capture (date and time), so splits go by capture day.
- SWIMCAT (Dev, Lee and Winkler 2015): one folder per category (``A-sky`` ... ``E-veil``) with
  ``images/*.png`` and ``X_info.csv`` (File, Date, ...); every patch carries one label.

Both are CC BY-NC 4.0: for evaluation, never for a model shipped with the package.

References
----------
Dev, S., Lee, Y. H. and Winkler, S. (2017). Color-based segmentation of sky/cloud images from
ground-based cameras. IEEE J. Sel. Top. Appl. Earth Obs. Remote Sens. 10, 231-242.
doi:10.1109/JSTARS.2016.2558474
Dev, S., Lee, Y. H. and Winkler, S. (2015). Categorization of cloud image patches using an
improved texton-based approach. IEEE ICIP 2015, 422-426. doi:10.1109/ICIP.2015.7350833
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.errors import BadInputError

__all__ = ["LabelledImage", "read_swimseg", "read_swimcat", "SWIMCAT_CLASSES"]

SWIMCAT_CLASSES = {"A-sky": "clear", "B-pattern": "pattern", "C-thick-dark": "thick",
                   "D-thick-white": "thick", "E-veil": "thin"}
"""SWIMCAT categories and the cloud class each stands for."""


@dataclass
class LabelledImage:
    """One labelled image: ``image`` (h, w, 3) uint8 RGB, ``mask`` (h, w) uint8 (0 clear,
    1 cloud, 255 unlabelled) or None, ``label`` (patch label) or None, ``day`` (YYYYMMDD),
    ``capture`` (day and time), ``name``."""

    name: str
    image: np.ndarray
    mask: np.ndarray | None
    label: str | None
    day: str
    capture: str


def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise BadInputError(str(path), "not a readable image")
    return img[..., ::-1].copy()


def read_swimseg(folder: str | Path, *, limit: int | None = None) -> list[LabelledImage]:
    """Read SWIMSEG patches with their masks and capture days (module docstring)."""
    import cv2

    root = Path(folder)
    meta_path = root / "metadata.csv"
    if not meta_path.is_file():
        raise BadInputError(str(root), "no metadata.csv: not a SWIMSEG folder")
    meta = pd.read_csv(meta_path, dtype=str)
    out = []
    for _, row in meta.iterrows():
        num = row["Number"].zfill(4)
        img = _read_rgb(root / "images" / f"{num}.png")
        gt = cv2.imread(str(root / "GTmaps" / f"{num}_GT.png"), cv2.IMREAD_GRAYSCALE)
        if gt is None:
            raise BadInputError(str(root / "GTmaps" / f"{num}_GT.png"), "missing mask")
        mask = (gt > 127).astype(np.uint8)
        out.append(LabelledImage(num, img, mask, None, str(row["Date"]),
                                 f"{row['Date']}T{str(row['Time']).zfill(6)}"))
        if limit and len(out) >= limit:
            break
    return out


def read_swimcat(folder: str | Path, *, per_class: int | None = None) -> list[LabelledImage]:
    """Read SWIMCAT patches with their category and capture day (module docstring)."""
    root = Path(folder)
    out = []
    for cat in SWIMCAT_CLASSES:
        d = root / cat
        if not d.is_dir():
            raise BadInputError(str(d), "SWIMCAT category folder missing")
        info = next(iter(sorted(d.glob("*_info.csv"))), None)
        meta = pd.read_csv(info, dtype=str) if info else None
        files = sorted((d / "images").glob("*.png"))
        days = {}
        if meta is not None:
            for _, r in meta.iterrows():
                days[str(r["File"])] = (str(r["Date"]), f"{r['Date']}T{r.get('Hour', '')}"
                                        f"{r.get('Min', '')}")
        for f in files[: per_class or None]:
            day, cap = days.get(f.stem, ("", ""))
            out.append(LabelledImage(f.stem, _read_rgb(f), None, cat, day, cap))
    return out
