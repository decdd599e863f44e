"""Realism figures of the sky twin beside the real WAHRSIS images (docs/TWIN.md).

Usage::

    python docs/make_twin_figures.py [--data ../shared/data] [--out docs/figures]

Writes ``twin_realism.png`` (real WAHRSIS 4 capture beside twin USI and TSI images: images,
red-blue ratio, RBR by class, brightness vs zenith angle), ``twin_conditions.png`` (twin HDR
images in several sky conditions, like seed figure 2.10), ``twin_csl.png`` (clear-sky RBR vs
zenith and sun-pixel angle from a clear twin day, like seed figures 4.4a / 4.7) and
``twin_kt_histogram.png`` (clear-sky index distribution of a broken-cloud twin day, like seed
figure 6.9). Prints the numbers behind them as JSON.

The real data: one WAHRSIS capture, 2015-10-29 12:58:01 Singapore time, BSD-3-Clause (Savoy et
al., FSavoy/cloud-base-reconstruction), see ``../shared/data/README.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from skycast.imaging.pipeline import process_raw_bracket  # noqa: E402
from skycast.imaging.tonemap import preview  # noqa: E402
from skycast.twin.generate import render_frame, sensor_records  # noqa: E402
from skycast.twin.render import fixed_pattern, prepare_camera, to_image, trace_radiance  # noqa: E402
from skycast.twin.scene import parse_scene  # noqa: E402
from skycast.twin.world import TwinWorld  # noqa: E402

SITE = {"id": "fig", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}
CU = {"id": "cu", "base_height_m": 1400, "cover_fraction": 0.4, "optical_depth": 14,
      "texture_scale_m": 1800, "velocity_ms": [6, 3], "grid_size": 1024, "seed": 1}
CI = {"id": "ci", "base_height_m": 7000, "cover_fraction": 0.3, "optical_depth": 1.5,
      "texture_scale_m": 6000, "grid_spacing_m": 80, "grid_size": 512, "seed": 2}


def _scene(layers, cams=None, haze=0.15):
    cams = cams or [{"id": "usi", "image_size": [600, 600]},
                    {"id": "tsi", "kind": "tsi", "image_size": [640, 480],
                     "projection": "equidistant", "base_exposure_s": 0.001}]
    return parse_scene({"id": "fig", "site": SITE, "cameras": cams, "layers": layers,
                        "aerosol": {"haze": haze}, "seed": 11})


def _wahrsis(data: Path, step: int = 6):
    """Medium exposure of WAHRSIS 4 (sun visible) downsampled, with each pixel's zenith angle."""
    import cv2
    import yaml

    geo = yaml.safe_load((data / "wahrsis-stereo" / "geometry.yaml").read_text())
    g = geo["imagers"]["wahrsis4"]
    f = data / "wahrsis-stereo" / "wahrsis4" / "2015-10-29-12-58-01-wahrsis4-med.jpg"
    img = cv2.imread(str(f), cv2.IMREAD_COLOR)[..., ::-1]
    img = cv2.resize(img, (img.shape[1] // step, img.shape[0] // step),
                     interpolation=cv2.INTER_AREA)
    cy, cx = (c / step for c in g["circle_center_px"])
    rad = g["circle_radius_px"] / step
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    r = np.hypot(xx - cx, yy - cy)
    # equisolid: r = R / sin(45 deg) sin(theta / 2)
    s = np.clip(r / rad * np.sin(np.radians(45)), 0, 1.5)
    zen = np.where(s <= np.sin(np.radians(45)), np.degrees(2 * np.arcsin(np.minimum(s, 1))),
                   np.nan)
    zen[zen > 80] = np.nan  # buildings and trees on the WAHRSIS horizon
    return img, zen, (cx, cy, rad)


def _rbr(img):
    f = img.astype(np.float32)
    return f[..., 0] / np.maximum(f[..., 2], 1.0)


def _profile(values, zen, bins):
    idx = np.digitize(zen, bins)
    return np.array([np.nanmedian(values[idx == i]) if np.any(idx == i) else np.nan
                     for i in range(1, len(bins))])


def realism(data: Path, out: Path) -> dict:
    real, zr, (cx, cy, rad) = _wahrsis(data)
    sc = _scene([CU])
    world = TwinWorld(sc)
    state = world.state("2024-05-01T20:00:00Z")
    vu, vt = (prepare_camera(c) for c in sc.cameras)
    dark, prnu = fixed_pattern(sc.cameras[0])
    fu = render_frame(vu, state, sc, fixed=(dark, prnu))
    ft = render_frame(vt, state, sc)
    hdr = process_raw_bracket(np.stack(fu.raw), sc.cameras[0].exposure_times_s,
                              bayer_pattern="RGGB", full_scale=4095, dark=dark, flat=prnu)
    prev = preview(hdr, size=(600, 600))
    rbr_real = np.where(np.isfinite(zr), _rbr(real), np.nan)
    rbr_u = np.where(vu.valid, hdr[..., 0] / np.maximum(hdr[..., 2], 1e-3), np.nan)
    rbr_t = np.where(vt.valid & (ft.cloud_class != 255), _rbr(ft.raw), np.nan)
    fig, ax = plt.subplots(3, 3, figsize=(15, 14))
    ax[0, 0].imshow(real)
    ax[0, 0].set_title("real: WAHRSIS 4, 2015-10-29 12:58 SGT (med exposure)")
    ax[0, 1].imshow(prev)
    ax[0, 1].set_title("twin USI-like HDR (tone-mapped preview)")
    ax[0, 2].imshow(ft.raw)
    ax[0, 2].set_title("twin TSI-like 8-bit JPEG (mirrored, shadowband)")
    for a, r in zip(ax[1], (rbr_real, rbr_u, rbr_t), strict=True):
        im = a.imshow(r, vmin=0.3, vmax=1.3, cmap="jet")
        plt.colorbar(im, ax=a, fraction=0.046)
        a.set_title("red-blue ratio")
    for a in ax[:2].ravel():
        a.set_xticks([])
        a.set_yticks([])
    bins = np.linspace(0.2, 1.4, 61)
    ax[2, 0].hist(rbr_real[np.isfinite(rbr_real)], bins, density=True, color="k",
                  histtype="step", label="real WAHRSIS 4 (all sky pixels, JPEG)")
    cls_u = fu.cloud_class
    for c, col, name in ((0, "tab:blue", "clear"), (1, "tab:orange", "thin"),
                         (2, "tab:gray", "thick")):
        m = (cls_u == c) & np.isfinite(rbr_u)
        ax[2, 0].hist(rbr_u[m], bins, density=True, histtype="step", color=col,
                      label=f"twin USI {name} (truth class)")
        m = (ft.cloud_class == c) & np.isfinite(rbr_t)
        ax[2, 0].hist(rbr_t[m], bins, density=True, histtype="step", color=col, ls="--",
                      label=f"twin TSI {name}")
    ax[2, 0].set_xlabel("RBR")
    ax[2, 0].set_ylabel("density")
    ax[2, 0].legend(fontsize=7)
    ax[2, 0].set_title("RBR of sky and cloud")
    zb = np.arange(0, 85, 5.0)
    zc = zb[:-1] + 2.5
    lum_real = real.astype(float).mean(-1)
    ax[2, 1].plot(zc, _profile(lum_real, zr, zb) / 255, "k-", label="real WAHRSIS 4 (JPEG/255)")
    lum_t = ft.raw.astype(float).mean(-1)
    zt = np.where(vt.valid & (ft.cloud_class != 255), vt.zenith_deg, np.nan)
    ax[2, 1].plot(zc, _profile(lum_t, zt, zb) / 255, "g--", label="twin TSI (JPEG/255)")
    zu = np.where(vu.valid & (cls_u != 255), vu.zenith_deg, np.nan)
    pu = _profile(prev.astype(float).mean(-1), zu, zb) / 255
    ax[2, 1].plot(zc, pu, "b-", label="twin USI preview (/255)")
    for c, ls in ((0, ":"), (2, "-.")):
        zz = np.where(vu.valid & (cls_u == c), vu.zenith_deg, np.nan)
        ax[2, 1].plot(zc, _profile(prev.astype(float).mean(-1), zz, zb) / 255, "b" + ls,
                      lw=1, label=f"twin USI preview, {'clear' if c == 0 else 'thick'} only")
    ax[2, 1].set_xlabel("pixel zenith angle [deg]")
    ax[2, 1].set_ylabel("median brightness")
    ax[2, 1].legend(fontsize=7)
    ax[2, 1].set_title("brightness vs zenith angle")
    pr = _profile(rbr_real, zr, zb)
    ax[2, 2].plot(zc, pr, "k-", label="real WAHRSIS 4, all pixels")
    for c, col in ((0, "tab:blue"), (2, "tab:gray")):
        zz = np.where(cls_u == c, vu.zenith_deg, np.nan)
        ax[2, 2].plot(zc, _profile(rbr_u, zz, zb), color=col,
                      label=f"twin USI HDR {'clear' if c == 0 else 'thick'}")
    ax[2, 2].set_xlabel("pixel zenith angle [deg]")
    ax[2, 2].set_ylabel("median RBR")
    ax[2, 2].legend(fontsize=7)
    ax[2, 2].set_title("RBR vs zenith angle")
    fig.tight_layout()
    fig.savefig(out / "twin_realism.png", dpi=60)
    plt.close(fig)
    q = lambda a: [round(float(v), 3) for v in np.nanpercentile(a, [10, 50, 90])]  # noqa: E731
    return {
        "real_wahrsis4_rbr_p10_p50_p90": q(rbr_real),
        "twin_usi_clear_rbr_p10_p50_p90": q(rbr_u[cls_u == 0]),
        "twin_usi_thin_rbr_p10_p50_p90": q(rbr_u[cls_u == 1]),
        "twin_usi_thick_rbr_p10_p50_p90": q(rbr_u[cls_u == 2]),
        "twin_tsi_clear_rbr_p10_p50_p90": q(rbr_t[ft.cloud_class == 0]),
        "twin_tsi_thick_rbr_p10_p50_p90": q(rbr_t[ft.cloud_class == 2]),
    }


def conditions(out: Path) -> dict:
    cases = [
        ("clear", [], 0.1, "2024-05-01T19:30Z"),
        ("hazy clear", [], 0.8, "2024-05-01T17:00Z"),
        ("broken cumulus", [CU], 0.15, "2024-05-01T20:00Z"),
        ("cumulus + cirrus", [CU, CI], 0.15, "2024-05-01T21:00Z"),
        ("thin cirrus", [{**CI, "cover_fraction": 0.7}], 0.15, "2024-05-01T18:30Z"),
        ("overcast", [{**CU, "cover_fraction": 0.97, "optical_depth": 25}], 0.15,
         "2024-05-01T20:00Z"),
    ]
    fig, ax = plt.subplots(2, 3, figsize=(13, 9))
    fracs = {}
    for a, (name, layers, haze, t) in zip(ax.ravel(), cases, strict=True):
        sc = _scene(layers, cams=[{"id": "usi", "image_size": [400, 400]}], haze=haze)
        v = prepare_camera(sc.cameras[0])
        st = TwinWorld(sc).state(t)
        dark, prnu = fixed_pattern(sc.cameras[0])
        f = render_frame(v, st, sc, fixed=(dark, prnu))
        hdr = process_raw_bracket(np.stack(f.raw), sc.cameras[0].exposure_times_s,
                                  bayer_pattern="RGGB", full_scale=4095, dark=dark, flat=prnu)
        a.imshow(preview(hdr, size=(400, 400)))
        sky = f.cloud_class != 255
        cf = float(np.mean(f.cloud_class[sky] > 0))
        fracs[name] = round(cf, 3)
        a.set_title(f"{name}: truth cloud fraction {cf:.2f}, sun zenith "
                    f"{st.sun_zenith_deg:.0f} deg", fontsize=9)
        a.set_xticks([])
        a.set_yticks([])
    fig.suptitle("twin USI-like HDR composites (tone-mapped), cf. seed figure 2.10")
    fig.tight_layout()
    fig.savefig(out / "twin_conditions.png", dpi=60)
    plt.close(fig)
    return {"conditions_cloud_fraction": fracs}


def csl(out: Path) -> dict:
    sc = _scene([], cams=[{"id": "usi", "image_size": [300, 300]}])
    world = TwinWorld(sc)
    v = prepare_camera(sc.cameras[0])
    times = world.daylight_times("2024-05-01")[::40]
    zb = np.arange(0, 91, 2.5)
    cb = np.arange(0, 181, 2.5)
    s = np.zeros((len(zb) - 1, len(cb) - 1))
    n = np.zeros_like(s)
    dark, prnu = fixed_pattern(sc.cameras[0])
    for t in times:
        st = world.state(t)
        f = render_frame(v, st, sc, fixed=(dark, prnu))
        hdr = process_raw_bracket(np.stack(f.raw), sc.cameras[0].exposure_times_s,
                                  bayer_pattern="RGGB", full_scale=4095, dark=dark, flat=prnu)
        chi = to_image(v, trace_radiance(v, st).chi_deg)
        ok = v.valid & (f.cloud_class == 0)
        rbr = hdr[..., 0][ok] / np.maximum(hdr[..., 2][ok], 1e-3)
        i = np.digitize(v.zenith_deg[ok], zb) - 1
        j = np.digitize(chi[ok], cb) - 1
        np.add.at(s, (i, j), rbr)
        np.add.at(n, (i, j), 1)
    mean = np.where(n > 0, s / np.maximum(n, 1), np.nan)
    fig, ax = plt.subplots(figsize=(7, 5))
    im = ax.pcolormesh(cb, zb, mean, vmin=0.4, vmax=1.2, cmap="jet")
    plt.colorbar(im, ax=ax, label="mean clear-sky RBR (HDR)")
    ax.set_xlabel("sun-pixel (scattering) angle [deg]")
    ax.set_ylabel("pixel zenith angle [deg]")
    ax.set_title(f"twin clear-sky library, {len(times)} images of 2024-05-01 "
                 "(cf. seed fig. 4.4a / 4.7)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "twin_csl.png", dpi=70)
    plt.close(fig)
    away = mean[(zb[:-1] < 60)][:, cb[:-1] > 50]
    return {"csl_images": len(times), "csl_rbr_zen_lt60_chi_gt50_median":
            round(float(np.nanmedian(away)), 3),
            "csl_rbr_min_max": [round(float(np.nanmin(mean)), 3),
                                round(float(np.nanmax(mean)), 3)]}


def kt_histogram(out: Path) -> dict:
    stations = [{"id": f"s{i}", "position_enu_m": [float(x), float(y), 0.0]}
                for i, (x, y) in enumerate(np.random.default_rng(5).uniform(-3000, 3000,
                                                                            (24, 2)))]
    sc = parse_scene({"id": "kt", "site": SITE, "cameras": [{"id": "u", "image_size": [64, 64]}],
                      "layers": [{**CU, "cover_fraction": 0.35}], "stations": stations,
                      "seed": 4, "cadence_s": 60, "min_sun_elevation_deg": 15})
    world = TwinWorld(sc)
    times = world.daylight_times("2024-05-01")
    ds = sensor_records(world, times)
    kt = (ds["ghi"] / ds["ghi_clear"]).values.ravel()
    kt = kt[np.isfinite(kt)]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    bins = np.arange(0, 1.5, 0.025)
    h, e, _ = ax.hist(kt, bins, density=True, color="tab:blue")
    ax.set_xlabel("clear-sky index kt = GHI / GHI_clear (measured, with sensor noise)")
    ax.set_ylabel("probability density")
    ax.set_title(f"twin: {len(stations)} stations, {len(times)} minutes of 2024-05-01, "
                 "cumulus cover 0.35 (cf. seed fig. 6.9)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "twin_kt_histogram.png", dpi=70)
    plt.close(fig)
    c = e[:-1] + 0.0125
    lo = c < 0.7
    return {"kt_samples": int(kt.size), "kt_clear_peak": round(float(c[~lo][np.argmax(h[~lo])]), 3),
            "kt_cloudy_peak": round(float(c[lo][np.argmax(h[lo])]), 3),
            "kt_fraction_above_1.15": round(float(np.mean(kt > 1.15)), 4)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.environ.get("SKYCAST_SHARED_DATA",
                                                     str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {}
    res.update(realism(Path(args.data), out))
    res.update(conditions(out))
    res.update(csl(out))
    res.update(kt_histogram(out))
    res["made"] = pd.Timestamp.now("UTC").isoformat()
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
