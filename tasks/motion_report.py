"""Report section of the motion stage: vectors over the cloud map and the twin truth comparison.

:func:`motion_report_section` reads the product ``motion/<instrument>`` (and, on a twin
archive, ``truth_layers``) and returns ``{"title", "text", "tables", "figures"}``: pandas
DataFrames and matplotlib Figures for the report writer to place (nothing is written here).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.report import ReportFigure
from skycast.report.figures import utc_time_axis
from skycast.storage.archive import Archive
from skycast.tasks.motion import _projector, estimate_block, product_name

__all__ = ["motion_report_section", "truth_comparison"]


def _dir_err(u, v, ut, vt):
    a = np.degrees(np.arctan2(u, v)) - np.degrees(np.arctan2(ut, vt))
    return (a + 180.0) % 360.0 - 180.0


def truth_comparison(archive: str, site: str, instrument: str, *,
                     camera: str = "auto") -> pd.DataFrame | None:
    """Evaluation against truth: filtered and raw motion against the twin layer nearest in
    apparent velocity (the twin's ``truth_layers`` is read here to score, never to estimate).

    The truth velocity of each layer is scaled to the product's map height
    (``(H / H_layer) (u, v)``, :func:`skycast.motion.layers.rescale`); rows: time, truth layer,
    speed error [%] and direction error [deg] of the raw and the filtered vectors.
    """
    arc = Archive(archive, "r")
    ds = arc.product(site, product_name(instrument, camera)).load()
    try:
        tl = arc.product(site, "truth_layers").load()
    except KeyError:
        return None
    Hs = (ds["map_height_m"].values if "map_height_m" in ds
          else np.full(ds.sizes["time"], float(ds.attrs["cloud_base_height_m"])))
    tl = tl.interp(time=ds["time"], method="nearest", kwargs={"fill_value": "extrapolate"})
    rows = []
    for i, t in enumerate(ds["time"].values):
        hs = tl["cloud_base_height"].values[i]
        ut = tl["u"].values[i] * Hs[i] / hs
        vt = tl["v"].values[i] * Hs[i] / hs
        u, v = float(ds["u"].values[i]), float(ds["v"].values[i])
        ur, vr = float(ds["u_raw"].values[i]), float(ds["v_raw"].values[i])
        k = int(np.nanargmin(np.hypot(ut - ur, vt - vr))) if np.isfinite(ur) else 0
        st = np.hypot(ut[k], vt[k])
        rows.append({"time": pd.Timestamp(t), "truth_layer": str(tl["layer"].values[k]),
                     "truth_u": ut[k], "truth_v": vt[k],
                     "raw_speed_err_pct": 100 * (np.hypot(ur, vr) / st - 1),
                     "raw_dir_err_deg": _dir_err(ur, vr, ut[k], vt[k]),
                     "filtered_speed_err_pct": 100 * (np.hypot(u, v) / st - 1),
                     "filtered_dir_err_deg": _dir_err(u, v, ut[k], vt[k]),
                     "flags": int(ds["flags"].values[i])})
    return pd.DataFrame(rows)


def motion_report_section(archive: str, site: str, instrument: str, *,
                          camera: str = "auto") -> dict:
    """Title, text, tables and figures of the motion stage for the report."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    arc = Archive(archive, "r")
    ds = arc.product(site, product_name(instrument, camera)).load()
    H = float(ds.attrs["cloud_base_height_m"])
    method = ds.attrs.get("method", "?")
    t = pd.DatetimeIndex(ds["time"].values)
    series = pd.DataFrame({"u_raw": ds["u_raw"].values, "v_raw": ds["v_raw"].values,
                           "u": ds["u"].values, "v": ds["v"].values,
                           "n_vectors": ds["n_vectors"].values, "flags": ds["flags"].values,
                           "cloud_fraction": ds["cloud_fraction"].values}, index=t)
    tables: dict[str, pd.DataFrame] = {"motion per time": series}
    cmp_ = truth_comparison(archive, site, instrument, camera=camera)
    text = (f"Cloud motion of {site}/{instrument} by `{method}` on pseudo-Cartesian cloud maps "
            f"at {H:.0f} m ({ds.attrs.get('height_source', '')}), camera "
            f"{ds.attrs.get('camera_source', ds.attrs.get('camera', '?'))}; level-2 screening and the "
            f"eq. 4.2 filter (seed section 4.3). {int((series['flags'] == 0).sum())} of "
            f"{len(series)} pairs accepted.")
    if cmp_ is not None:
        summ = pd.DataFrame({
            "median |speed error| [%]": [np.nanmedian(np.abs(cmp_["raw_speed_err_pct"])),
                                         np.nanmedian(np.abs(cmp_["filtered_speed_err_pct"]))],
            "median |direction error| [deg]": [np.nanmedian(np.abs(cmp_["raw_dir_err_deg"])),
                                               np.nanmedian(np.abs(cmp_["filtered_dir_err_deg"]))],
            "std of u [m/s]": [np.nanstd(series["u_raw"]), np.nanstd(series["u"])],
        }, index=["raw", "filtered"])
        tables["truth"] = summ
        tables["truth per time"] = cmp_
        text += (" Evaluation against truth (the twin's layer nearest in apparent velocity, "
                 f"scaled to the map height; truth only scores, it does not feed the motion): raw {summ.iloc[0, 0]:.1f} % / {summ.iloc[0, 1]:.1f} deg, "
                 f"filtered {summ.iloc[1, 0]:.1f} % / {summ.iloc[1, 1]:.1f} deg.")
    figures: dict[str, Figure | ReportFigure] = {}
    # vectors over the cloud map of the middle pair
    i = len(t) // 2
    proj, sky, kind, band = _projector(archive, site, instrument, camera, H, 256)
    tt = [(t[i] - pd.Timedelta(seconds=float(ds["dt"].values[i]))).isoformat(),
          t[i].isoformat()]
    try:
        from skycast.tasks.motion import _frame

        rec = estimate_block(archive, site, instrument, tt, method="ncc", height_m=H,
                             camera=camera)[0]
        m, _ = _frame(arc, site, instrument, t[i], proj, sky, kind, band)
    except Exception:  # noqa: BLE001 - a figure never stops the report
        rec, m = None, None
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    if m is not None:
        g = proj.grid
        ext = [g.east_m[0] / 1e3, g.east_m[-1] / 1e3, g.north_m[0] / 1e3, g.north_m[-1] / 1e3]
        axes[0].imshow(m, origin="lower", extent=ext, cmap="Blues_r")
        vec_ok = np.asarray(rec["vec_corr"]) > 0.8
        ve = (g.east_m[0] + np.asarray(rec["vec_col"]) * g.spacing_m) / 1e3
        vn = (g.north_m[0] + np.asarray(rec["vec_row"]) * g.spacing_m) / 1e3
        axes[0].quiver(ve[vec_ok], vn[vec_ok], np.asarray(rec["vec_u"])[vec_ok],
                       np.asarray(rec["vec_v"])[vec_ok], color="orange", scale=250,
                       width=0.003, label="NCC vectors (corr > 0.8)")
        axes[0].quiver([0], [0], [ds["u"].values[i]], [ds["v"].values[i]], color="red",
                       scale=60, label="filtered (u, v)")
        axes[0].legend(fontsize=7, loc="upper right")
        axes[0].set_title(f"{t[i]:%H:%M:%S} UTC, red-blue ratio map at {H:.0f} m")
        axes[0].set_xlabel("east [km]")
        axes[0].set_ylabel("north [km]")
        axes[0].text(0.02, 0.02, f"{int(vec_ok.sum())} NCC vectors > 0.8", color="k",
                     transform=axes[0].transAxes, fontsize=8)
    ax = axes[1]
    ax.plot(t, series["u_raw"], ".", ms=3, color="C0", alpha=0.5, label="u raw")
    ax.plot(t, series["v_raw"], ".", ms=3, color="C1", alpha=0.5, label="v raw")
    ax.plot(t, series["u"], "-", color="C0", label="u filtered")
    ax.plot(t, series["v"], "-", color="C1", label="v filtered")
    if cmp_ is not None:
        ax.plot(t, cmp_["truth_u"], "k--", lw=0.8, label="truth (scaled to map height)")
        ax.plot(t, cmp_["truth_v"], "k--", lw=0.8)
    ax.set_ylabel("velocity on the cloud map [m/s]")
    ax.set_title("east (u) and north (v) components", fontsize=9)
    utc_time_axis(ax, t.values)
    ax.legend(fontsize=7)
    fig.tight_layout()
    figures["motion_vectors"] = ReportFigure(fig, name="motion_vectors.png", caption=(
        f"Left: the cloud map (red-blue ratio, pseudo-Cartesian at {H:.0f} m; east and north "
        "[km] from the camera) of the middle image pair, with the block-matching (NCC) vectors "
        "whose correlation exceeds 0.8 (orange) and the filtered motion (red). Right: the east "
        "(u) and north (v) cloud velocity [m/s] of every pair over time (UTC): dots the raw "
        "median vector, lines after the eq. 4.2 filter"
        + ("; dashed the twin's true layer velocity scaled to the map height." if cmp_
           is not None else ".")))
    return {"title": "Cloud motion (seed section 4.3)", "text": text, "tables": tables,
            "figures": figures}
