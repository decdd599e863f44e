"""The height stage in the demo: the twin pair against its truth and the real WAHRSIS pair.

:func:`demo_heights` runs ``configs/pairs/twin-demo.yaml`` on a demo archive (a few times,
heights against the twin's layer truth and per-pixel cloud-base truth) and
``configs/pairs/wahrsis.yaml`` on the real data (dense DP heights and the GPM height against the
published sparse result); :func:`height_report_section` turns its result into the content of a
report section: a title, a paragraph, tables (pandas DataFrames) and figures (matplotlib
``Figure`` objects, built with the object-oriented API; nothing is shown or saved here).

Measured (2-core shared machine, load 15-20): the twin part about 20-40 s per time at the demo's
320 px images, the WAHRSIS part about 60-90 s with ``wahrsis_reduce=4`` (HDR merge of both
brackets, DP, GPM).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from skycast.report import ReportFigure
from skycast.storage.configs import default_configs_dir
from skycast.times import to_utc

__all__ = ["DemoHeights", "demo_heights", "height_report_section", "pair_figure",
           "PUBLISHED_WAHRSIS"]

PUBLISHED_WAHRSIS = {"mean_height_m": 725.15, "p10_height_m": 404.89, "matched_points": 365,
                     "std_height_m": 184.82, "mean_ray_distance_m": 23.73}
"""Savoy et al. (2017) sparse result for the WAHRSIS pair (../shared/data geometry.yaml)."""
WAHRSIS_TIME = "2015-10-29T04:58:01Z"


@dataclass
class DemoHeights:
    """What :func:`demo_heights` computed: JSON-safe ``summary`` and the in-memory results."""

    summary: dict = field(default_factory=dict)
    twin: list = field(default_factory=list)  # (record, HeightResult, inputs, truth dict)
    wahrsis: dict = field(default_factory=dict)  # method -> (record, HeightResult, inputs)
    seconds: float = 0.0


def _truth_at(archive: str, site: str, camera: str, t: pd.Timestamp, res, inputs) -> dict:
    """Layer truth at t and the per-point truth base of the ray camera 1 sees (twin)."""
    from skycast.height.pair import fisheye_pixels
    from skycast.storage.archive import Archive

    arc = Archive(archive, "r")
    out = {}
    try:
        lay = arc.product(site, "truth_layers").load()
        i = int(np.argmin(np.abs(to_utc(lay["time"].values, source="truth_layers",
                                        timezone="UTC") - t)))
        out["layers_m"] = sorted(float(v) for v in lay["cloud_base_height"].values[i])
    except KeyError:
        out["layers_m"] = []
    try:
        base = arc.product(site, f"truth_cloud_base/{camera}")
        tt = to_utc(base["time"].values, source="truth_cloud_base", timezone="UTC")
        hit = np.flatnonzero(tt == t)
        if hit.size and res.rectified is not None and res.rows.size:
            da = base["cloud_base_height"]  # aligned with the image cube: along its slots
            img = np.asarray(da.isel({da.dims[0]: int(hit[-1])}).values)
            x, y = fisheye_pixels(res.rectified.pair, inputs[0].camera.model,
                                  res.cols.astype(float), res.rows.astype(float))
            r = np.clip(np.round(y).astype(int), 0, img.shape[0] - 1)
            c = np.clip(np.round(x).astype(int), 0, img.shape[1] - 1)
            truth = img[r, c]
            ok = np.isfinite(truth)
            if ok.any():
                e = np.abs(res.heights_m[ok] - truth[ok]) / truth[ok]
                out["point_median_abs_rel"] = float(np.median(e))
                out["point_p80_abs_rel"] = float(np.percentile(e, 80))
                out["points_with_truth"] = int(ok.sum())
    except KeyError:
        pass
    return out


def _first_day_times(pair_path: str, archive: str, day: str | None = None) -> list[str]:
    """Pair times of ``day`` (UTC), else of the first UTC day on which the reference camera has
    images."""
    from skycast.tasks.height import pair_times

    if day is not None:
        return pair_times(pair_path, day, archive=archive)
    from skycast.storage.stereo import capture_times, instrument_config, load_pair

    pair, site, cdir = load_pair(pair_path, archive=archive)
    cam = pair.cameras[0]
    inst, _ = instrument_config(pair, cam, site, cdir)
    tt, _ = capture_times(pair, cam, site, inst, None)
    for day in sorted({t.strftime("%Y-%m-%d") for t in tt}):
        times = pair_times(pair_path, day, archive=archive)
        if times:
            return times
    return []


def demo_heights(archive: str | None, data_dir: str | None, *, n_times: int = 3,
                 twin_pair: str | None = None, wahrsis_pair: str | None = None,
                 wahrsis_reduce: int | None = 4, method: str = "dp",
                 day: str | None = None) -> DemoHeights:
    """Heights of the demo twin pair (``archive``) and of the WAHRSIS pair (``data_dir``).

    Twin: ``n_times`` times spread over ``day`` (UTC; default the first day with image pairs), compared with the
    archive's ``truth_layers`` and ``truth_cloud_base/<camera>`` products when present. Either
    part is skipped, with the reason in ``summary``, when its inputs are absent (no twin images
    or calibrations in the archive, no real data). Nothing is written.
    """
    from skycast.errors import SkycastError
    from skycast.storage.stereo import load_pair
    from skycast.tasks.height import clean_json, run_stereo

    t_start = time.perf_counter()
    cfg = default_configs_dir() / "pairs"
    out = DemoHeights()
    twin_pair = twin_pair or str(cfg / "twin-demo.yaml")
    wahrsis_pair = wahrsis_pair or str(cfg / "wahrsis.yaml")
    if archive:
        try:
            _, site, _ = load_pair(twin_pair, archive=archive)
            times = _first_day_times(twin_pair, archive, day)
            pick = [times[int(i)] for i in np.linspace(0, len(times) - 1, n_times)] \
                if len(times) >= n_times else times
            rows = []
            for t in pick:
                rec, res, inp = run_stereo(twin_pair, t, archive=archive, method=method,
                                           keep_rectified=True)
                truth = _truth_at(archive, site.id, inp[0].camera.id,
                                  pd.Timestamp(rec["time"]), res, inp)
                out.twin.append((rec, res, inp, truth))
                rows.append({k: rec[k] for k in ("time", "height_p20_m", "height_p50_m",
                                                 "height_p80_m", "n_points", "seconds")}
                            | {"layers_m": [lay["height_m"] for lay in rec["layers"]],
                               "truth": truth})
            out.summary["twin"] = rows
        except SkycastError as exc:
            out.summary["twin"] = {"skipped": str(exc)}
    else:
        out.summary["twin"] = {"skipped": "no archive"}
    if data_dir:
        try:
            rows = {}
            for name in (method, "gpm"):
                rec, res, inp = run_stereo(wahrsis_pair, WAHRSIS_TIME, data_dir=data_dir,
                                           method=name, keep_rectified=True,
                                           reduce=wahrsis_reduce)
                out.wahrsis[name] = (rec, res, inp)
                h = res.heights_m
                rows[name] = {k: rec[k] for k in ("height_p20_m", "height_p50_m",
                                                  "height_p80_m", "n_points", "seconds")} | {
                    "mean_height_m": float(np.mean(h)) if h.size else None,
                    "p10_height_m": float(np.percentile(h, 10)) if h.size else None}
            out.summary["wahrsis"] = {"methods": rows, "published": PUBLISHED_WAHRSIS,
                                      "reduce": wahrsis_reduce}
        except SkycastError as exc:
            out.summary["wahrsis"] = {"skipped": str(exc)}
    else:
        out.summary["wahrsis"] = {"skipped": "no real data folder"}
    out.seconds = time.perf_counter() - t_start
    out.summary["seconds"] = round(out.seconds, 1)
    out.summary = clean_json(out.summary)
    return out


def _display(rgb: np.ndarray) -> np.ndarray:
    """Tone-mapped display image of rectified radiance (log scale, NaN black)."""
    g = np.asarray(rgb, float)
    ok = np.isfinite(g).all(axis=-1) & (g > 0).all(axis=-1)
    if not ok.any():
        return np.zeros(g.shape)
    lg = np.log(np.where(ok[..., None], g, 1.0))
    lo, hi = np.percentile(lg[ok], [1, 99.5])
    return np.where(ok[..., None], np.clip((lg - lo) / max(hi - lo, 1e-9), 0, 1), 0.0)


def pair_figure(res, title: str, *, truth_m=None, published=None, gpm_m=None):
    """Rectified pair, height map and height histogram of a result (matplotlib Figure)."""
    from matplotlib.figure import Figure

    rect = res.rectified
    fig = Figure(figsize=(15, 4.2))
    axes = fig.subplots(1, 4)
    for ax, img, g, cam in ((axes[0], rect.rgb1, rect.img1, 1), (axes[1], rect.rgb2, rect.img2,
                                                                   2)):
        if img is not None:
            ax.imshow(_display(img))
        else:
            ax.imshow(np.where(np.isfinite(g), g, np.nan), cmap="gray")
        cl = rect.cloud1 if cam == 1 else rect.cloud2
        ax.contour(cl.astype(float), levels=[0.5], colors="orange", linewidths=0.4)
        ax.set_title(f"rectified camera {cam} (cloud mask outlined)", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    hm = res.height_map_m
    finite = hm[np.isfinite(hm)]
    vmin, vmax = (np.percentile(finite, [2, 98]) if finite.size else (0, 1))
    im = axes[2].imshow(hm, cmap="viridis", vmin=vmin, vmax=vmax)
    axes[2].set_title(f"height map ({res.method}) [m]", fontsize=9)
    axes[2].set_xticks([])
    axes[2].set_yticks([])
    fig.colorbar(im, ax=axes[2], fraction=0.046)
    ax = axes[3]
    if finite.size:
        ax.hist(finite, bins=80, color="0.4")
    for h in truth_m or []:
        ax.axvline(h, color="red", lw=1.2, label="truth layer")
    if published:
        ax.axvline(published["mean_height_m"], color="red", lw=1.2, label="published mean")
        ax.axvline(published["p10_height_m"], color="red", ls="--", lw=1.2,
                   label="published P10")
    if gpm_m is not None:
        ax.axvline(gpm_m, color="tab:blue", lw=1.2, label="GPM")
    ax.set_xlabel("height above the reference camera [m]")
    ax.set_ylabel("points")
    if truth_m or published or gpm_m is not None:
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _pair_caption(what: str, lines: str) -> str:
    return (f"{what}. From the left: the two cameras' images rectified so that a cloud point "
            "lies on the same column in both (cloud mask outlined in orange); the height of "
            "every matched point above the reference camera [m] (colour scale beside it); the "
            f"histogram of those heights [m] (points per bin){lines}.")


def height_report_section(result: DemoHeights) -> dict:
    """Title, text, tables (DataFrames) and figures (matplotlib Figures) of the height section."""
    tables, figures = {}, {}
    text = ["Cloud base heights from two cameras (seed chapter 5): pseudo-images, column-wise "
            "rectification, 41 x 41 NCC, scanline dynamic programming (method "
            "`dp`), compared with the whole-image height search of Nguyen and Kleissl (`gpm`)."]
    tw = result.summary.get("twin")
    if isinstance(tw, list) and tw:
        rows = []
        for (rec, _res, _inp, truth) in result.twin:
            rows.append({"time (UTC)": rec["time"], "P20 [m]": rec["height_p20_m"],
                         "P50 [m]": rec["height_p50_m"], "P80 [m]": rec["height_p80_m"],
                         "points": rec["n_points"],
                         "layers found [m]": ", ".join(f"{lay['height_m']:.0f}"
                                                       for lay in rec["layers"]),
                         "truth layers [m] (evaluation)": ", ".join(f"{v:.0f}" for v in
                                                       truth.get("layers_m", [])),
                         "median |error| vs pixel truth (evaluation)": truth.get("point_median_abs_rel"),
                         "seconds": rec["seconds"]})
        tables["twin pair usi1/usi2"] = pd.DataFrame(rows)
        rec, res, _inp, truth = result.twin[len(result.twin) // 2]
        if res.rectified is not None:
            figures["stereo_twin"] = ReportFigure(pair_figure(
                res, f"twin usi1/usi2 at {rec['time']}", truth_m=truth.get("layers_m")),
                name="stereo_twin.png", caption=_pair_caption(
                    f"The twin pair usi1/usi2 at {rec['time']} (UTC)",
                    "; red lines the twin's true layer bases (evaluation only)"))
        text.append("Twin: the demo's two USI-like cameras (about 1 km apart) under cumulus at "
                    "1.4 km and thin cirrus at 7 km; calibrations fitted by the demo, the "
                    "detected cloud classes (cloud_class) as the cloud mask. Evaluation against "
                    "truth: the truth columns score the heights against the twin's layers and "
                    "the base of the cloud each ray of camera 1 meets first; truth does not "
                    "feed the heights.")
    elif isinstance(tw, dict):
        text.append(f"Twin part skipped: {tw.get('skipped')}.")
    wa = result.summary.get("wahrsis")
    if isinstance(wa, dict) and "methods" in wa:
        pub = wa["published"]
        rows = [{"method": name, "mean [m]": r["mean_height_m"], "P10 [m]": r["p10_height_m"],
                 "P20 [m]": r["height_p20_m"], "P50 [m]": r["height_p50_m"],
                 "P80 [m]": r["height_p80_m"], "points": r["n_points"],
                 "seconds": r["seconds"]} for name, r in wa["methods"].items()]
        rows.append({"method": "published (Savoy et al. 2017, sparse SIFT)",
                     "mean [m]": pub["mean_height_m"], "P10 [m]": pub["p10_height_m"],
                     "P20 [m]": None, "P50 [m]": None, "P80 [m]": None,
                     "points": pub["matched_points"], "seconds": None})
        tables["WAHRSIS pair (real)"] = pd.DataFrame(rows)
        dp = next((v for k, v in result.wahrsis.items() if k != "gpm"), None)
        g = result.wahrsis.get("gpm")
        if dp is not None and dp[1].rectified is not None:
            figures["stereo_wahrsis"] = ReportFigure(pair_figure(
                dp[1], f"WAHRSIS 3/4, {WAHRSIS_TIME} (published poses)",
                published=pub, gpm_m=g[0]["height_p50_m"] if g else None),
                name="stereo_wahrsis.png", caption=_pair_caption(
                    f"The real WAHRSIS pair 3/4 at {WAHRSIS_TIME} with the published poses",
                    "; red the published mean (solid) and 10th percentile (dashed) of Savoy "
                    "et al. 2017" + ("; blue the whole-image search (GPM) height" if g else "")))
        text.append("Real: the WAHRSIS pair (101 m baseline) with the published poses, cloud "
                    "mask by a red-blue ratio threshold (a stand-in until a detection stage "
                    "provides masks). The published poses place the sun 1.3 and 3.3 deg from "
                    "where the images show it; at this baseline such errors move heights by "
                    "tens of percent, for the published sparse result as for these.")
    elif isinstance(wa, dict):
        text.append(f"WAHRSIS part skipped: {wa.get('skipped')}.")
    text.append(f"Wall time of this section: {result.seconds:.0f} s.")
    return {"title": "Cloud height from two cameras", "text": "\n\n".join(text),
            "tables": tables, "figures": figures}
