"""Report content of the detect stage: product summary, method table against twin truth,
previews beside class masks. Reads through ``storage``; returns DataFrames and Figures."""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.report import ReportFigure
from skycast.times import to_utc

__all__ = ["detect_report", "method_table", "CLASS_COLOURS"]

CLASS_COLOURS = {0: (70, 130, 220), 1: (200, 200, 120), 2: (245, 245, 245), 255: (0, 0, 0)}
"""Display colours of the classes in figures (clear blue, thin yellow-grey, thick white)."""


def _row(da, i: int) -> np.ndarray:
    """Row ``i`` along the leading (slot or time) dimension of a product aligned with a cube."""
    return np.asarray(da.isel({da.dims[0]: i}).values)


def colour_classes(cls: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8 picture of a class raster."""
    out = np.zeros(cls.shape + (3,), np.uint8)
    for k, c in CLASS_COLOURS.items():
        out[cls == k] = c
    return out


def method_table(archive: str, site: str, instrument: str, *, max_images: int = 40,
                 methods: list[str] | None = None, min_sun_deg: float = 5.0,
                 max_zenith_deg: float | None = None, day: str | None = None,
                 edge_px: int = 0, method_kw: dict | None = None) -> pd.DataFrame:
    """Every method against the twin's truth on up to ``max_images`` images spread over the
    cube (or one UTC ``day``): accuracy (3 classes), binary accuracy (thin and thick both
    cloud), the confusion rows (truth clear / thin / thick -> detected) and the time per
    image [s]. Pixels within ``min_sun_deg`` of the sun are left out, and with ``edge_px``
    the truth-clear pixels within that many pixels of truth cloud (mixed in the image).
    ``method_kw`` maps a method name to extra keyword options (e.g. ``{"csl": {"thick":
    0.3}}``, for choosing thresholds on tuning days)."""
    import time

    from skycast.camera.solar import sun_position
    from skycast.detect.evaluate import confusion, scores
    from skycast.detect.frame import detect_frame
    from skycast.detect.interface import METHODS, SolarGeometry, encodings
    from skycast.storage.archive import Archive
    from skycast.tasks.detect import (
        _view,
        camera_geometry,
        load_csl,
        method_options,
    )

    arc = Archive(archive, "r")
    truth = arc.product(site, f"truth_cloud_class/{instrument}")
    done_mask = arc.image_ledger(site, instrument).done_mask()
    if day is not None:
        tt = pd.DatetimeIndex(arc.image_times(site, instrument))
        d0 = pd.Timestamp(day)
        done_mask = done_mask[: len(tt)] & (tt >= d0) & (tt < d0 + pd.Timedelta(days=1))
    done = np.flatnonzero(done_mask)
    if done.size == 0:
        return pd.DataFrame()
    slots = done[np.linspace(0, done.size - 1, min(max_images, done.size)).astype(int)]
    slots = np.unique(slots)
    g = arc.root[f"{site}/images/{instrument}"]
    h, w = int(g["image"].shape[1]), int(g["image"].shape[2])
    model, cal_id = camera_geometry(arc, site, instrument)
    zen, az, vv = _view(model.to_json(), h, w)
    cfg = arc.site_config(site)
    times = to_utc(arc.image_times(site, instrument)[slots], source="image times",
                   timezone="UTC")
    zs, azs = sun_position(times, cfg.latitude, cfg.longitude, cfg.altitude_m)
    lib = load_csl(archive, site, instrument)
    names = methods or [m for m in METHODS.names() if m != "csl" or lib is not None]
    rows = []
    conf = {m: np.zeros((3, 3), np.int64) for m in names}
    ran: set[str] = set()  # methods that accept the camera's encoding
    secs = {m: 0.0 for m in names}
    for k, s in enumerate(slots):
        enc = arc.image_encoding(site, instrument, slot=int(s))
        img = arc.radiance_slot(site, instrument, int(s))
        t = _row(truth["cloud_class"], int(s))
        sky = t != 255
        geo = SolarGeometry(zen, az, float(zs[k]), float(azs[k]), cal_id, view=vv)
        chi = vv.scattering_deg(zs[k], azs[k])
        m = sky & (chi >= min_sun_deg)
        if edge_px:
            import cv2

            cloud = ((t == 1) | (t == 2)).astype(np.uint8)
            k = 2 * edge_px + 1
            m &= ~(cv2.dilate(cloud, np.ones((k, k), np.uint8)).astype(bool) & (t == 0))
        if max_zenith_deg is not None:
            m &= zen <= max_zenith_deg
        for name in names:
            if enc not in encodings(name):
                continue
            ran.add(name)
            kw = {"library": lib} if name == "csl" else method_options(name)
            kw.update((method_kw or {}).get(name, {}))
            t0 = time.perf_counter()
            p = detect_frame(img, encoding=enc, sky=sky, geometry=geo, method=name,
                             method_options=kw).classes
            secs[name] += time.perf_counter() - t0
            conf[name] += confusion(t, p, m)
    for name in names:
        if name not in ran:
            continue
        sc = scores(conf[name])
        c = sc["confusion"]
        rows.append({"method": name, "images": len(slots), "accuracy": sc["accuracy"],
                     "binary_accuracy": sc["binary_accuracy"],
                     "clear->clear/thin/thick": "/".join(f"{v:.2f}" for v in c[0]),
                     "thin->clear/thin/thick": "/".join(f"{v:.2f}" for v in c[1]),
                     "thick->clear/thin/thick": "/".join(f"{v:.2f}" for v in c[2]),
                     "s_per_image": secs[name] / len(slots)})
    return pd.DataFrame(rows)


def _has_product(arc, site: str, name: str) -> bool:
    try:
        arc.product(site, name)
    except KeyError:
        return False
    return True


def detect_report(archive: str, site: str, instruments: list[str] | None = None, *,
                  truth: bool = True, max_images: int = 40) -> dict:
    """The report section (see :func:`skycast.flows.detect.report_section`)."""
    import matplotlib.pyplot as plt

    from skycast.storage.archive import Archive
    from skycast.tasks.detect import CLASS_PRODUCT

    arc = Archive(archive, "r")
    insts = instruments or arc.instruments(site)
    summary, tables, figures = [], {}, {}
    have_truth = False
    for inst in insts:
        try:
            ds = arc.product(site, f"{CLASS_PRODUCT}/{inst}")
        except KeyError:
            continue
        done = arc.product_ledger(site, f"{CLASS_PRODUCT}/{inst}").done_mask()[
            : ds.sizes["time"]]
        idx = np.flatnonzero(done)
        cf = ds["cloud_fraction"].values[idx]
        summary.append({"instrument": inst, "method": ds.attrs.get("method"),
                        "images": int(idx.size),
                        "csl_version": ds.attrs.get("csl_version"),
                        "calibration_id": ds.attrs.get("calibration_id"),
                        "mean_cloud_fraction": float(np.nanmean(cf)) if idx.size else np.nan,
                        "mean_thin_fraction": float(np.nanmean(ds["thin_fraction"].values[idx]))
                        if idx.size else np.nan,
                        "mean_thick_fraction": float(np.nanmean(
                            ds["thick_fraction"].values[idx])) if idx.size else np.nan})
        if idx.size:
            i = int(idx[idx.size // 2])
            prev = arc.root[f"{site}/previews/{inst}/preview"][i]
            cls = _row(ds["cloud_class"], i)
            fig, ax = plt.subplots(1, 2, figsize=(8, 4))
            ax[0].imshow(prev)
            ax[0].set_title(f"{inst} {np.datetime_as_string(ds['time'].values[i], 's')}Z",
                            fontsize=9)
            ax[1].imshow(colour_classes(cls), interpolation="nearest")
            ax[1].set_title("clear (blue) / thin (yellow) / thick (white)", fontsize=9)
            for a in ax:
                a.axis("off")
            fig.tight_layout()
            when = np.datetime_as_string(ds["time"].values[i], "s")
            figures[f"detect_{inst}"] = ReportFigure(fig, name=f"detect_{inst}.png", caption=(
                f"{inst} at {when} UTC, the middle image of the run. Left: the camera's "
                f"preview. Right: the cloud classes by `{ds.attrs.get('method')}`: clear sky "
                "blue, thin cloud yellow, thick cloud white; black is not sky (horizon, "
                "obstructions, the sun disc)."))
            plt.close(fig)  # rendered to PNG above
        if truth and _has_product(arc, site, f"truth_cloud_class/{inst}"):
            have_truth = True
            try:
                tables[f"methods_{inst}"] = method_table(archive, site, inst,
                                                         max_images=max_images)
            except Exception as exc:  # noqa: BLE001 - a report never fails on one table
                tables[f"methods_{inst}"] = pd.DataFrame([{"error": str(exc)}])
    tables = {"summary": pd.DataFrame(summary), **tables}
    text = ("Cloud detection (seed section 4.2): classes 0 clear, 1 thin, 2 thick, 255 not sky "
            "per image, chunk-aligned with the image cube, with cloud fractions. ")
    if have_truth:
        text += ("Evaluation against truth: the method tables score every method against the "
                 "twin's truth classes outside 5 deg of the sun (accuracy over three classes; "
                 "binary: thin and thick both cloud); truth only scores, the detection never "
                 "reads it.")
    return {"title": "Cloud detection", "text": text, "tables": tables, "figures": figures}
