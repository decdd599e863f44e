"""Make the image-ingestion figures (docs/figures/ingest_*.png) and print their numbers as JSON.

Real data: the WAHRSIS stereo capture in ../shared/data/wahrsis-stereo (BSD-3-Clause; Savoy et
al., WAHRSIS, NTU Singapore, repository FSavoy/cloud-base-reconstruction): two cameras, three
8-bit JPEG exposures each (exposure times from configs/instruments/wahrsis*.yaml). Each bracket is
merged as HDR with skycast.imaging (Debevec-Malik response recovery, then merge).

Synthetic data: a 12-bit USI-like raw bracket with the seed's noise numbers, for the photon-
transfer check of the linear composite (seed sec. 2.5.6, Fig. 2.11b).

Usage: python docs/make_ingest_figures.py [--data ../shared/data] [--step 2]
``--step`` decimates the images (every n-th pixel; codes unchanged) to bound memory and time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from scipy import ndimage  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skycast.imaging.hdr import composite_linear, composite_noise  # noqa: E402
from skycast.imaging.response import merge_radiance, recover_response  # noqa: E402
from skycast.imaging.tonemap import preview  # noqa: E402
from skycast.storage.configs import load_config  # noqa: E402

OUT = ROOT / "docs" / "figures"
CAMS = ("wahrsis3", "wahrsis4")
LUMA = np.array([0.2126, 0.7152, 0.0722])
COLOURS = ("tab:red", "tab:green", "tab:blue")


def load_bracket(data: Path, cam: str, step: int):
    cfg = load_config(ROOT / "configs" / "instruments" / f"{cam}.yaml", "instrument")
    imgs = []
    for label in cfg.exposure_labels:
        path = data / "wahrsis-stereo" / cam / f"2015-10-29-12-58-01-{cam}-{label}.jpg"
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SystemExit(f"{path}: cannot read image")
        imgs.append(np.ascontiguousarray(bgr[::step, ::step, ::-1]))
    h, w = imgs[0].shape[:2]
    rr, cc = np.mgrid[0:h, 0:w] * step
    c0, r0 = cfg.circle_center_xy_px
    inside = (rr - r0) ** 2 + (cc - c0) ** 2 < (0.95 * cfg.circle_radius_px) ** 2
    return cfg, imgs, inside


def crop_box(cfg, step, shape):
    c0, r0 = (v / step for v in cfg.circle_center_xy_px)
    rad = cfg.circle_radius_px / step
    r_a, r_b = int(max(0, r0 - rad)), int(min(shape[0], r0 + rad))
    c_a, c_b = int(max(0, c0 - rad)), int(min(shape[1], c0 + rad))
    return slice(r_a, r_b), slice(c_a, c_b)


def fig_previews(results, step):
    fig, axes = plt.subplots(2, 4, figsize=(16, 8.8))
    for row, (cam, r) in enumerate(results.items()):
        sl = crop_box(r["cfg"], step, r["imgs"][0].shape)
        for j, (im, label) in enumerate(zip(r["imgs"], r["cfg"].exposure_labels, strict=True)):
            ax = axes[row, j]
            ax.imshow(im[sl])
            ax.set_title(f"{cam} {label}: {r['cfg'].exposure_times_s[j] * 1e3:g} ms JPEG")
        axes[row, 3].imshow(preview(r["E"][sl], size=800, method="reinhard"))
        axes[row, 3].set_title(f"{cam} HDR merge, Reinhard preview")
    for ax in axes.ravel():
        ax.set_axis_off()
    fig.suptitle("WAHRSIS 2015-10-29 12:58:01 SGT: 8-bit brackets and their HDR merge "
                 "(Debevec-Malik response recovered per camera)")
    fig.tight_layout()
    fig.savefig(OUT / "ingest_previews.png", dpi=66)
    plt.close(fig)


def fig_response(results):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for ax, (cam, r) in zip(axes, results.items(), strict=True):
        z = np.arange(256)
        for c in range(3):
            ax.plot(z, r["g"][:, c], color=COLOURS[c], label=f"skycast {'RGB'[c]}")
            ax.plot(z, r["g_cv"][:, c], color=COLOURS[c], ls=":", label=f"OpenCV {'RGB'[c]}")
        ax.set_xlabel("pixel value Z")
        ax.set_title(f"{cam}: log inverse response g(Z) = ln(E dt)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("g(Z), g(128) = 0")
    axes[0].legend(ncol=2, fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "ingest_response.png", dpi=90)
    plt.close(fig)


def binned(z, val, min_count=100):
    counts = np.bincount(z, minlength=256)
    codes = np.array([v for v in range(255) if counts[v] >= min_count])
    order = np.argsort(z, kind="stable")
    zs, vs = z[order], val[order]
    bounds = np.searchsorted(zs, np.arange(257))
    q = np.array([np.percentile(vs[bounds[v]:bounds[v + 1]], [25, 50, 75]) for v in codes])
    return codes, q


def fig_monotonic(results):
    fig, axes = plt.subplots(2, 3, figsize=(15, 8), sharey="row")
    stats = {}
    for row, (cam, r) in enumerate(results.items()):
        inside = r["inside"]
        for j, im in enumerate(r["imgs"]):
            ax = axes[row, j]
            for c in range(3):
                codes, q = binned(im[..., c][inside], r["E"][..., c][inside])
                steps_all = np.diff(q[:, 1])
                above = codes >= 3  # codes 0..2: the JPEG black level / noise floor
                steps = np.diff(q[above, 1])
                stats[f"{cam}/{r['cfg'].exposure_labels[j]}/{'RGB'[c]}"] = {
                    "codes": int(codes.size),
                    "code_range": [int(codes[0]), int(codes[-1])],
                    "non_increasing_steps_codes_ge_3": int(np.sum(steps <= 0)),
                    "min_relative_step_codes_ge_3": round(float(np.min(steps / q[above][:-1, 1])), 5),
                    "non_increasing_steps_all_codes": int(np.sum(steps_all <= 0)),
                }
                ax.fill_between(codes, q[:, 0], q[:, 2], color=COLOURS[c], alpha=0.2, lw=0)
                ax.plot(codes, q[:, 1], color=COLOURS[c], lw=1.2, label="RGB"[c])
            ax.set_yscale("log")
            ax.set_title(f"{cam} {r['cfg'].exposure_labels[j]} "
                         f"({r['cfg'].exposure_times_s[j] * 1e3:g} ms)")
            ax.set_xlabel("pixel value in this exposure (codes with >= 100 sky pixels, < 255)")
            ax.grid(alpha=0.3, which="both")
        axes[row, 0].set_ylabel("merged relative radiance (median, IQR)")
    axes[0, 0].legend()
    fig.suptitle("Merged radiance rises monotonically with each exposure's pixel value "
                 "(pixels inside the sky circle)")
    fig.tight_layout()
    fig.savefig(OUT / "ingest_monotonic.png", dpi=85)
    plt.close(fig)
    return stats


def sun_region(r):
    sat = np.all(r["imgs"][0] == 255, axis=-1)
    lab, n = ndimage.label(sat)
    if n == 0:
        return None
    sizes = ndimage.sum(sat, lab, range(1, n + 1))
    return lab == (1 + int(np.argmax(sizes)))


def fig_sun(results, step):
    cam = "wahrsis4"
    r = results[cam]
    lum = r["E"] @ LUMA
    sun = sun_region(r)
    cy, cx = ndimage.center_of_mass(sun)
    sky = r["inside"] & ~sun
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.2))
    sl = crop_box(r["cfg"], step, lum.shape)
    im0 = axes[0].imshow(np.where(r["inside"], lum, np.nan)[sl], norm=LogNorm())
    axes[0].plot(cx - sl[1].start, cy - sl[0].start, "w+", ms=14)
    axes[0].set_title(f"{cam} merged luminance (log scale); + = sun region")
    fig.colorbar(im0, ax=axes[0], fraction=0.046)
    half = int(150 / step) + 10
    ys = slice(int(cy) - half, int(cy) + half)
    xs = slice(int(cx) - half, int(cx) + half)
    im1 = axes[1].imshow(lum[ys, xs], norm=LogNorm())
    axes[1].contour(sun[ys, xs], levels=[0.5], colors="w", linewidths=0.8)
    axes[1].set_title("zoom on the sun: white = saturated in all three exposures")
    fig.colorbar(im1, ax=axes[1], fraction=0.046)
    # radial profile of luminance about the sun centre
    h, w = lum.shape
    yy, xx = np.mgrid[0:h, 0:w]
    rad_px = np.hypot(yy - cy, xx - cx) * step
    rmax = 1200
    sel = r["inside"] & (rad_px < rmax)
    bins = np.arange(0, rmax + 10, 10)
    idx = np.digitize(rad_px[sel], bins)
    prof = [np.percentile(lum[sel][idx == k], [5, 50, 95]) if np.any(idx == k) else [np.nan] * 3
            for k in range(1, len(bins))]
    prof = np.array(prof)
    axes[2].fill_between(bins[:-1], prof[:, 0], prof[:, 2], alpha=0.25)
    axes[2].plot(bins[:-1], prof[:, 1], label="median")
    axes[2].axhline(np.percentile(lum[sky], 99.9), color="k", ls="--",
                    label="99.9th percentile of the rest of the sky")
    axes[2].set_yscale("log")
    axes[2].set_xlabel("distance from the sun-region centre [full-resolution px]")
    axes[2].set_ylabel("merged luminance (5-50-95 %)")
    axes[2].legend()
    axes[2].grid(alpha=0.3, which="both")
    axes[2].set_title("finite everywhere, brightest at the sun")
    fig.tight_layout()
    fig.savefig(OUT / "ingest_sun.png", dpi=80)
    plt.close(fig)
    return {
        "sun_centre_px_full_res": [round(cy * step, 1), round(cx * step, 1)],
        "sun_region_px_decimated": int(sun.sum()),
        "all_finite": bool(np.all(np.isfinite(r["E"]))),
        "sun_min_luminance": float(lum[sun].min()),
        "sky_p99_9_luminance": float(np.percentile(lum[sky], 99.9)),
        "sky_median_luminance": float(np.median(lum[sky])),
        "image_max_in_sun": bool(sun.ravel()[np.argmax(lum)]),
    }


def fig_synthetic():
    """Photon-transfer check of the linear composite on a synthetic 12-bit bracket."""
    rng = np.random.default_rng(2014)
    shape = (512, 512)
    t = (0.0015, 0.006, 0.024)
    radiance = np.exp(rng.uniform(np.log(400), np.log(60000), shape))
    bias = 40 + rng.normal(0, 1.5, shape)
    frames = []
    for tk in t:
        s = radiance * tk / t[-1]
        c = rng.poisson(s / 0.174) * 0.174 + bias + rng.normal(0, 3.6, shape)
        frames.append(np.clip(np.rint(c), 0, 4095).astype(np.uint16))
    hdr, n = composite_linear(np.stack(frames), t, full_scale=4095, dark=bias)
    sigma = composite_noise(radiance, t, full_scale=4095, bias_counts=40,
                            read_noise_counts=3.6)
    resid = hdr - radiance
    bins = np.geomspace(400, 60000, 40)
    idx = np.digitize(radiance.ravel(), bins)
    meas = np.array([np.std(resid.ravel()[idx == k]) for k in range(1, len(bins))])
    pred = np.array([np.median(sigma.ravel()[idx == k]) for k in range(1, len(bins))])
    centres = np.sqrt(bins[:-1] * bins[1:])
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    axes[0].loglog(centres, meas, "o", ms=4, label="measured RMS of (HDR - truth)")
    axes[0].loglog(centres, pred, "-", label="predicted shot + read noise (eq. 2.7 form)")
    axes[0].set_xlabel("true radiance [counts at the 16t exposure]")
    axes[0].set_ylabel("RMS noise [counts]")
    axes[0].set_title("12-bit t/4t/16t composite: noise vs prediction (cf. seed Fig. 2.11b)")
    axes[0].legend()
    axes[0].grid(alpha=0.3, which="both")
    ok = (n > 0) & np.isfinite(sigma)
    zsc = resid[ok] / sigma[ok]
    axes[1].hist(zsc, bins=120, range=(-6, 6), density=True, alpha=0.6, label="(HDR - truth) / sigma")
    xg = np.linspace(-6, 6, 200)
    axes[1].plot(xg, np.exp(-xg**2 / 2) / np.sqrt(2 * np.pi), "k", label="N(0, 1)")
    axes[1].set_title(f"normalised residuals: mean {zsc.mean():.3f}, std {zsc.std():.3f}")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(OUT / "ingest_synthetic_noise.png", dpi=90)
    plt.close(fig)
    return {"z_mean": round(float(zsc.mean()), 4), "z_std": round(float(zsc.std()), 4),
            "median_abs_rel_error": round(float(np.median(np.abs(resid[ok]) / radiance[ok])), 5),
            "valid_fraction": round(float(ok.mean()), 4)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=os.environ.get("SKYCAST_SHARED_DATA", ROOT.parent / "shared" / "data"))
    ap.add_argument("--step", type=int, default=2)
    args = ap.parse_args(argv)
    data = Path(args.data)
    OUT.mkdir(parents=True, exist_ok=True)
    results, summary = {}, {"step": args.step}
    for cam in CAMS:
        cfg, imgs, inside = load_bracket(data, cam, args.step)
        g = recover_response(imgs, cfg.exposure_times_s)
        e = merge_radiance(imgs, cfg.exposure_times_s, g)
        cal = cv2.createCalibrateDebevec(256, 10.0)
        resp = cal.process([im[..., ::-1].copy() for im in imgs],
                           np.asarray(cfg.exposure_times_s, np.float32))
        g_cv = np.log(resp[:, 0, ::-1].astype(np.float64))
        tt = np.asarray(cfg.exposure_times_s)
        ratios = []
        for a, b in [(0, 1), (1, 2)]:
            za, zb = imgs[a][..., 1].astype(int), imgs[b][..., 1].astype(int)
            ok = inside & (za >= 20) & (za <= 230) & (zb >= 20) & (zb <= 230)
            ratios.append({"pair": f"{cfg.exposure_labels[a]}->{cfg.exposure_labels[b]}",
                           "exif_ratio": round(float(tt[b] / tt[a]), 4),
                           "recovered_median_ratio": round(float(np.median(
                               np.exp(g[zb[ok], 1] - g[za[ok], 1]))), 4)})
        results[cam] = dict(cfg=cfg, imgs=imgs, inside=inside, g=g, g_cv=g_cv, E=e)
        summary[cam] = {
            "shape": list(imgs[0].shape),
            "g_monotonic_3_252": bool(np.all(np.diff(g[3:253], axis=0) > 0)),
            "max_abs_g_diff_vs_opencv_20_240": round(float(np.abs(g - g_cv)[20:241].max()), 4),
            "exposure_ratios": ratios,
            "finite": bool(np.all(np.isfinite(e))),
            "saturated_in_shortest_px": int(np.all(imgs[0] == 255, axis=-1).sum()),
        }
    fig_previews(results, args.step)
    fig_response(results)
    summary["monotonic"] = fig_monotonic(results)
    summary["sun_wahrsis4"] = fig_sun(results, args.step)
    r3 = results["wahrsis3"]
    sun3 = sun_region(r3)
    lum3 = r3["E"] @ LUMA
    summary["sun_wahrsis3"] = {
        "sun_region_px_decimated": int(sun3.sum()),
        "sun_min_luminance": float(lum3[sun3].min()),
        "sky_p99_9_luminance": float(np.percentile(lum3[r3["inside"] & ~sun3], 99.9)),
        "image_max_in_sun": bool(sun3.ravel()[np.argmax(lum3)]),
    }
    summary["synthetic_12bit"] = fig_synthetic()
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
