"""Cloud-detection figures and the numbers of docs/DETECT.md.

Usage::

    python docs/make_detect_figures.py [--data ../shared/data] [--out docs/figures]
        [--twin-archive A] [--parts swimseg,histograms,twin,cross,wahrsis] [--every N]

Parts (each adds its numbers to ``detect_figures.json``):

- ``swimseg``: accuracy of every geometry-free method on the real SWIMSEG patches, pooled over
  pixels and averaged by capture day (patches of one capture share a sky), thin and thick both
  cloud; the twin-trained shipped model's figure is the **realism figure**.
  Figure ``detect_swimseg.png``.
- ``cross``: a model trained on SWIMSEG (for evaluation only: CC BY-NC) with its capture days
  split in two folds (train on one, test on the other), and the same model trained on all of
  SWIMSEG applied to twin truth; beside the twin-trained model on the same twin frames.
- ``histograms``: RBR and relative brightness of clear and cloudy pixels, twin TSI-like JPEG
  (:data:`skycast.twin.tone.TSI_TONE`, random clouds under the demo scene's aerosol, pixels
  30-55 deg from the zenith as
  SWIMSEG's patches) against SWIMSEG, split into the 2013-2014 capture days (used to set the
  twin's camera response) and the held-out 2015 days. Figure ``detect_histograms.png``.
- ``twin``: every method against twin truth on the days of ``--twin-archive`` (a partly cloudy
  and a thin-cirrus day, with a clear day before them for the clear-sky library), outside 5 deg
  of the sun; also without the pixels within 2 px of a truth cloud edge.
- ``wahrsis``: ``detect-folder``'s default method on the real WAHRSIS frames (no labels):
  figure ``detect_wahrsis.png`` with the masks beside the images.

Real data: SWIMSEG (Dev, Lee and Winkler 2017, CC BY-NC 4.0) and WAHRSIS (Savoy et al.,
BSD-3-Clause), see ``../shared/data/README.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

GEOMETRY_FREE = ["learned", "hyta", "rbr", "nrbr", "saturation"]


def _swimseg(data: Path, every: int):
    from skycast.storage.labels import read_swimseg

    return read_swimseg(data / "cloud-labels" / "swimseg")[::every]


def part_swimseg(items, out: Path) -> dict:
    from skycast.detect.evaluate import binary_scores
    from skycast.detect.interface import get_method
    from skycast.tasks.detect import method_options

    res = {}
    for name in GEOMETRY_FREE:
        opts = method_options(name)
        tot = {"tp": 0, "fp": 0, "fn": 0, "tn": 0}
        by_day: dict[str, list[float]] = {}
        t0 = time.perf_counter()
        for it in items:
            s = binary_scores(it.mask, get_method(name)(it.image, **opts))
            for k in tot:
                tot[k] += s[k]
            by_day.setdefault(it.day, []).append(s["accuracy"])
        n = sum(tot.values())
        res[name] = {
            "pixel_accuracy": (tot["tp"] + tot["tn"]) / n,
            "precision": tot["tp"] / max(1, tot["tp"] + tot["fp"]),
            "recall": tot["tp"] / max(1, tot["tp"] + tot["fn"]),
            "day_mean_accuracy": float(np.mean([np.mean(v) for v in by_day.values()])),
            "by_day": {d: round(float(np.mean(v)), 4) for d, v in sorted(by_day.items())},
            "patches": len(items), "days": len(by_day),
            "s_per_patch": (time.perf_counter() - t0) / len(items)}
        print(name, {k: round(v, 3) for k, v in res[name].items()
                     if isinstance(v, float)}, flush=True)
    fig, ax = plt.subplots(figsize=(10, 4))
    days = sorted(res[GEOMETRY_FREE[0]]["by_day"])
    x = np.arange(len(days))
    for k, name in enumerate(GEOMETRY_FREE):
        ax.bar(x + (k - 2) * 0.16, [res[name]["by_day"][d] for d in days], width=0.16,
               label=f"{name} ({res[name]['day_mean_accuracy']:.3f})")
    ax.set_xticks(x, days, rotation=60, fontsize=7)
    ax.set_ylim(0.3, 1.0)
    ax.set_ylabel("pixel accuracy (mean over the day's patches)")
    ax.set_title("SWIMSEG real patches by capture day (thin + thick = cloud); "
                 "learned = trained on twin truth only")
    ax.legend(fontsize=7, ncol=5)
    fig.tight_layout()
    fig.savefig(out / "detect_swimseg.png", dpi=100)
    plt.close(fig)
    return res


def part_cross(items, twin_frames, out: Path) -> dict:
    from skycast.detect.evaluate import binary_scores, confusion, scores
    from skycast.detect.learned import LearnedModel, detect_learned
    from skycast.detect.training import labelled_samples, train_booster
    from skycast.storage.models import load_learned_model

    days = sorted({it.day for it in items})
    folds = [set(days[0::2]), set(days[1::2])]
    res = {"folds": [sorted(f) for f in folds]}
    accs = []
    for k in (0, 1):
        tr = [it for it in items if it.day in folds[k]]
        te = [it for it in items if it.day not in folds[k]]
        x, y, _ = labelled_samples(((it.image, it.mask) for it in tr), pixels_per_image=1500)
        m = LearnedModel(train_booster(x, y, params={"max_bin": 63}, rounds=40), {"run_px": 400}, "cv")
        tot = np.zeros(4)
        for it in te:
            s = binary_scores(it.mask, detect_learned(it.image, model=m))
            tot += [s["tp"], s["fp"], s["fn"], s["tn"]]
        accs.append(float((tot[0] + tot[3]) / tot.sum()))
    res["swimseg_trained_on_held_out_days"] = accs
    x, y, _ = labelled_samples(((it.image, it.mask) for it in items), pixels_per_image=1500)
    m_sw = LearnedModel(train_booster(x, y, params={"max_bin": 63}, rounds=40), {"run_px": 400}, "sw")
    c_sw = np.zeros((3, 3), np.int64)
    c_tw = np.zeros((3, 3), np.int64)
    shipped = load_learned_model()
    for img, cls, _ in twin_frames:
        c_sw += confusion(cls, detect_learned(img, sky=cls != 255, model=m_sw))
        c_tw += confusion(cls, detect_learned(img, sky=cls != 255, model=shipped))
    res["swimseg_trained_on_twin"] = scores(c_sw)
    res["twin_trained_on_twin"] = scores(c_tw)
    print("cross", json.dumps({"cv": accs,
                               "sw_on_twin": res["swimseg_trained_on_twin"]["binary_accuracy"],
                               "twin_on_twin": res["twin_trained_on_twin"]["binary_accuracy"]}),
          flush=True)
    return res


def part_histograms(items, out: Path, n_frames: int = 8) -> dict:
    from skycast.detect.training import random_twin_scene, render_display_frame
    from skycast.twin.render import prepare_camera
    from skycast.twin.scene import Aerosol
    from skycast.twin.tone import TSI_TONE

    rng = np.random.default_rng(5)
    tw = {"clear": [], "cloud": []}
    k = 0
    while k < n_frames:
        # random clouds under the demo scene's aerosol (haze 0.15, stray light 0.12)
        sc = random_twin_scene(rng, size_px=256)
        sc = sc.model_copy(update={"aerosol": Aerosol(haze=0.15, stray_light=0.12)})
        t = pd.Timestamp("2022-06-01 19:00", tz="UTC") + pd.Timedelta(
            hours=float(rng.uniform(-3, 3)), days=int(rng.integers(0, 200)))
        img, cls = render_display_frame(sc, t, rng, tone=TSI_TONE, jpeg_quality=85)
        zen = prepare_camera(sc.cameras[0]).zenith_deg
        # SWIMSEG patches look 30-54 deg from the zenith: compare the same band of the twin
        band = (zen >= 30) & (zen <= 55)
        cls = np.where(band, cls, 255).astype(np.uint8)
        sky = cls != 255
        if not sky.any():
            continue
        i = img.astype(np.float32)
        r = (i[..., 0] + 1) / (i[..., 2] + 1)
        b = i.mean(-1) / np.median(i.mean(-1)[sky])  # relative to the band's median
        tw["clear"].append(np.c_[r[cls == 0], b[cls == 0]])
        tw["cloud"].append(np.c_[r[(cls == 1) | (cls == 2)], b[(cls == 1) | (cls == 2)]])
        k += 1
    tw = {kk: np.vstack(v) for kk, v in tw.items()}
    real = {}
    for grp, sel in (("2013-2014", lambda d: d < "20150101"), ("2015", lambda d: d >= "20150101")):
        acc = {"clear": [], "cloud": []}
        for it in items:
            if not sel(it.day):
                continue
            i = it.image.astype(np.float32)
            r = (i[..., 0] + 1) / (i[..., 2] + 1)
            b = i.mean(-1) / np.median(i.mean(-1))
            acc["clear"].append(np.c_[r[it.mask == 0][::7], b[it.mask == 0][::7]])
            acc["cloud"].append(np.c_[r[it.mask == 1][::7], b[it.mask == 1][::7]])
        real[grp] = {kk: np.vstack(v) for kk, v in acc.items()}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    stats = {}
    for j, (feat, rng_f, lab) in enumerate(((0, (0.1, 1.4), "R / B (8-bit codes)"),
                                            (1, (0.2, 2.0), "brightness / image median"))):
        for i, cl in enumerate(("clear", "cloud")):
            ax = axes[i, j]
            for name, d, st in (("twin TSI-like JPEG", tw, "-"),
                                ("SWIMSEG 2013-2014 (tuning)", real["2013-2014"], "--"),
                                ("SWIMSEG 2015 (held out)", real["2015"], ":")):
                v = d[cl][:, feat]
                ax.hist(v, bins=70, range=rng_f, density=True, histtype="step", ls=st,
                        lw=1.5, label=name)
                stats[f"{name} {cl} {lab} p10/p50/p90"] = np.round(
                    np.percentile(v, [10, 50, 90]), 3).tolist()
            ax.set_title(f"{cl} pixels", fontsize=9)
            ax.set_xlabel(lab)
            ax.legend(fontsize=7)
    fig.suptitle("twin against real: colour and brightness of clear and cloudy pixels")
    fig.tight_layout()
    fig.savefig(out / "detect_histograms.png", dpi=100)
    plt.close(fig)
    for k2, v in stats.items():
        print(k2, v, flush=True)
    return stats


def part_twin(archive: str, out: Path, max_images: int) -> dict:
    """Methods against twin truth per camera and day (see the module docstring)."""
    from skycast.storage.archive import Archive
    from skycast.tasks.detect import build_csl
    from skycast.tasks.detect_report import method_table

    arc = Archive(archive, "r")
    site = arc.sites()[0]
    t = pd.DatetimeIndex(arc.image_times(site, arc.instruments(site)[0]))
    days = sorted({d.strftime("%Y-%m-%d") for d in t})
    res = {"site": site, "days": days}
    for inst in arc.instruments(site):
        res[f"csl_{inst}"] = build_csl(archive, site, inst, days[0], days[0])
    for inst in arc.instruments(site):
        for day in days[1:]:
            for variant, kw in (("all", {}), ("no_edges", {"edge_px": 2})):
                tab = method_table(archive, site, inst, max_images=max_images, day=day, **kw)
                res[f"{inst} {day} {variant}"] = tab.to_dict(orient="records")
                print(inst, day, variant, flush=True)
                print(tab.to_string(index=False), flush=True)
    return res


def part_wahrsis(data: Path, out: Path) -> dict:
    import cv2

    from skycast.detect.interface import DEFAULT_METHOD, cloud_fraction, detect
    from skycast.detect.sky_region import find_sky_region
    from skycast.tasks.detect import method_options
    from skycast.tasks.detect_report import colour_classes

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    res = {}
    for k, cam in enumerate(("wahrsis3", "wahrsis4")):
        f = data / "wahrsis-stereo" / cam / f"2015-10-29-12-58-01-{cam}-med.jpg"
        img = cv2.imread(str(f))[..., ::-1].copy()
        t0 = time.perf_counter()
        reg = find_sky_region(img)
        cls = detect(img, DEFAULT_METHOD, sky=reg.sky, **method_options(DEFAULT_METHOD))
        res[cam] = {**cloud_fraction(cls), "kind": reg.kind,
                    "seconds": round(time.perf_counter() - t0, 2), "notes": reg.notes}
        small = cv2.resize(img, (600, 400), interpolation=cv2.INTER_AREA)
        axes[k, 0].imshow(small)
        axes[k, 0].set_title(f"{cam} (med exposure)", fontsize=9)
        axes[k, 1].imshow(cv2.resize(colour_classes(cls), (600, 400),
                                     interpolation=cv2.INTER_NEAREST))
        axes[k, 1].set_title(f"{DEFAULT_METHOD}: cloud {res[cam]['total']:.0%} (thin "
                             f"{res[cam]['thin']:.0%}); black = not sky", fontsize=9)
    for a in axes.ravel():
        a.axis("off")
    fig.tight_layout()
    fig.savefig(out / "detect_wahrsis.png", dpi=100)
    plt.close(fig)
    print("wahrsis", res, flush=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--twin-archive")
    ap.add_argument("--parts", default="swimseg,cross,histograms,wahrsis,twin")
    ap.add_argument("--every", type=int, default=1, help="use every N-th SWIMSEG patch")
    ap.add_argument("--max-images", type=int, default=12, help="twin images per camera-day")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    data = Path(a.data)
    parts = set(a.parts.split(","))
    jpath = out / "detect_figures.json"
    res: dict = {}
    items = _swimseg(data, a.every) if parts & {"swimseg", "cross", "histograms"} else None
    if "swimseg" in parts:
        res["swimseg"] = part_swimseg(items, out)
    if "cross" in parts:
        from skycast.detect.training import twin_frames

        res["cross"] = part_cross(items, list(twin_frames(8, seed=99, size_px=320)), out)
    if "histograms" in parts:
        res["histograms"] = part_histograms(items, out)
    if "wahrsis" in parts:
        res["wahrsis"] = part_wahrsis(data, out)
    if "twin" in parts and a.twin_archive:
        res["twin"] = part_twin(a.twin_archive, out, a.max_images)
    res["made"] = pd.Timestamp.now("UTC").isoformat()
    # parts may run in separate processes: merge with what is on disk now
    now = json.loads(jpath.read_text()) if jpath.is_file() else {}
    jpath.write_text(json.dumps({**now, **res}, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
