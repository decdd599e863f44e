"""Monte Carlo uncertainty of the sun-based calibration (seed section 3.6.3, figs. 3.4-3.5).

A ground-truth camera (the seed's case-3 parameters of Table 3.2) images one synthetic solar arc
(every 30 s from sunrise to sunset on 2013-05-13 at the ARM SGP site, about 1,650 points with
theta_s < 89.625 deg). For each noise level sigma_j, N_t trials add independent normal errors of
standard deviation sigma_j to both pixel coordinates, calibrate, and record the true RMSE of the
fitted model against the noise-free points (eq. 3.26, as a root mean square) and the fitted
parameters. Their distributions per sigma_j are the curves of figures 3.4 and 3.5.

These functions are pure; ``flows/calibrate.py`` runs the trials in parallel over Dask.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from skycast.camera.calibrate import calibrate
from skycast.camera.model import CameraModel
from skycast.camera.track import error_metrics, measurement_error

__all__ = [
    "SGP_SITE",
    "seed_case3_truth",
    "synthetic_arc",
    "run_trials",
    "summarize",
    "plot_curves",
    "TRIAL_FIELDS",
]

SGP_SITE = {"latitude": 36.604043, "longitude": -97.484856, "altitude_m": 318.0}
"""USI 1.8 at the ARM Southern Great Plains site (seed section 3.4.1)."""

TRIAL_FIELDS = ("true_rmse_px", "fit_rmse_px", "std_m_px", "alpha_x_px", "alpha_y_px", "skew", "x0_px",
                "y0_px", "rotation_deg", "tilt_deg", "tilt_azimuth_deg", "stage")


def seed_case3_truth(image_size: tuple[int, int] = (2048, 2048)) -> CameraModel:
    """Ground truth of section 3.6.3: the case-3 parameters of Table 3.2, no distortion.

    alpha_x = alpha_y = 601.32 px, s = 2.57e-3, (x0, y0) = (871.96, 883.00) px, tilt 2.46 deg
    toward azimuth 140.16 deg, and a camera rotation of 47.91 deg (Table 3.2's phi_xz, taken
    here as the azimuth of the camera +x axis); the USI sensor is 2048 x 2048 px.
    """
    return CameraModel(projection="equisolid", image_size=image_size, alpha_x_px=601.32,
                       alpha_y_px=601.32, skew=2.57e-3, x0_px=871.96, y0_px=883.00,
                       rotation_deg=47.91, tilt_deg=2.46, tilt_azimuth_deg=140.16)


def synthetic_arc(truth: CameraModel, *, date: str = "2013-05-13", step_s: float = 30.0,
                  site: dict[str, float] | None = None, max_zenith_deg: float = 89.625
                  ) -> dict[str, np.ndarray]:
    """Noise-free sun track of one day: times, sun directions and the true pixels.

    Returns
    -------
    dict with ``time`` (UTC DatetimeIndex), ``zenith_deg``, ``azimuth_deg``, ``x_px``, ``y_px``
        for every time with the sun above ``max_zenith_deg`` and inside the field of view.
    """
    import pandas as pd

    from skycast.camera.solar import solar_hour_angle, sun_position

    site = site or SGP_SITE
    day = pd.Timestamp(date, tz="UTC")
    # a window wide enough for any longitude: local day +- 14 h around UTC noon shift
    centre = day + pd.Timedelta(hours=12 - site["longitude"] / 15.0)
    t = pd.date_range(centre - pd.Timedelta(hours=12), centre + pd.Timedelta(hours=12),
                      freq=pd.Timedelta(seconds=step_s))
    zen, az = sun_position(t, site["latitude"], site["longitude"], site["altitude_m"])
    x, y = truth.project(zen, az)
    ok = (zen < max_zenith_deg) & np.isfinite(x)
    return {"time": t[ok], "zenith_deg": zen[ok], "azimuth_deg": az[ok], "x_px": x[ok],
            "y_px": y[ok], "hour_angle_deg": solar_hour_angle(t[ok], site["longitude"])}


def run_trials(truth: CameraModel, arc: dict[str, np.ndarray], sigma_px: float, seed: int,
               n_trials: int, *, first: int = 0, select: str = "bic", stages: int = 3,
               center_xy_px: tuple[float, float] | None = None,
               radius_px: float | None = None) -> dict[str, np.ndarray]:
    """Run ``n_trials`` calibrations at noise ``sigma_px`` (per coordinate) [px].

    The random generator is ``numpy.random.default_rng([seed, trial])`` per trial (trials
    ``first .. first + n_trials - 1``), so any split of the trials over workers gives the same
    numbers. The initial image circle defaults to
    the true 90 deg ring (what a Hough transform of the synthetic image circle returns).

    Returns
    -------
    dict of ndarray (n_trials,) keyed by :data:`TRIAL_FIELDS`.
    """
    if center_xy_px is None:
        center_xy_px = (truth.x0_px, truth.y0_px)
    if radius_px is None:
        radius_px = 0.5 * (truth.alpha_x_px + truth.alpha_y_px) * float(np.sqrt(2.0))
    x, y = arc["x_px"], arc["y_px"]
    out = {k: np.full(n_trials, np.nan) for k in TRIAL_FIELDS}
    for i in range(n_trials):
        rng = np.random.default_rng([int(seed), int(first) + i])
        xn = x + rng.normal(0.0, sigma_px, x.size)
        yn = y + rng.normal(0.0, sigma_px, x.size)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = calibrate(xn, yn, arc["zenith_deg"], arc["azimuth_deg"],
                            projection=truth.projection, image_size=truth.image_size,
                            mirrored=truth.mirrored, center_xy_px=center_xy_px, radius_px=radius_px,
                            select=select, stages=stages, fit_backward=False)
        m = res.model
        out["true_rmse_px"][i] = error_metrics(res.predicted_x_px - x,
                                               res.predicted_y_px - y)["rmse_px"]
        out["fit_rmse_px"][i] = res.rmse_px
        if "hour_angle_deg" in arc:
            out["std_m_px"][i] = measurement_error(xn, yn, arc["hour_angle_deg"],
                                                   np.zeros(x.size))["std_m_px"]
        for k in TRIAL_FIELDS[3:-1]:
            out[k][i] = getattr(m, k)
        out["stage"][i] = res.stage
    return out


def summarize(trials: dict[str, np.ndarray], truth: CameraModel, sigma_px: float
              ) -> dict[str, Any]:
    """Mean and the 5/25/50/75/95 percentiles of each trial field (figs. 3.4 and 3.5).

    Also returns, for the focal lengths and principal point, the half-width of the central
    90 % interval divided by sigma and by the mean measured STD_m (eq. 3.19; about
    sigma * sqrt(2) for isotropic noise) -- the seed's ``alpha +- 0.05 STD_m`` and
    ``x0 +- 0.25 STD_m`` rules -- and the bias from the truth.
    """
    s: dict[str, Any] = {"sigma_px": float(sigma_px),
                         "n_trials": int(np.isfinite(trials["true_rmse_px"]).sum())}
    for k, v in trials.items():
        v = np.asarray(v, float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            continue
        q = np.percentile(v, [5, 25, 50, 75, 95])
        s[k] = {"mean": float(v.mean()), "std": float(v.std()), "p5": float(q[0]),
                "p25": float(q[1]), "p50": float(q[2]), "p75": float(q[3]), "p95": float(q[4])}
    std_m = s.get("std_m_px", {}).get("mean", np.nan)
    for k in ("alpha_x_px", "alpha_y_px", "x0_px", "y0_px"):
        if k in s and sigma_px > 0:
            half = 0.5 * (s[k]["p95"] - s[k]["p5"])
            s[k]["half_width_90_over_sigma"] = half / sigma_px
            s[k]["half_width_90_over_std_m"] = half / std_m
            s[k]["bias_px"] = s[k]["mean"] - float(getattr(truth, k))
    return s


def plot_curves(summaries: list[dict[str, Any]], truth: CameraModel):
    """Figures 3.4 (true RMSE) and 3.5 (alpha_x, alpha_y, x0, y0) versus sigma.

    Returns
    -------
    (fig_rmse, fig_params) : matplotlib Figures (nothing is written).
    """
    from matplotlib.figure import Figure

    summaries = sorted(summaries, key=lambda d: d["sigma_px"])
    sig = np.array([d["sigma_px"] for d in summaries])

    def band(ax, key, ref=None):
        g = [d[key] for d in summaries]
        ax.fill_between(sig, [v["p5"] for v in g], [v["p95"] for v in g], alpha=0.25,
                        color="C0", label="90 %")
        ax.fill_between(sig, [v["p25"] for v in g], [v["p75"] for v in g], alpha=0.45,
                        color="C0", label="50 %")
        ax.plot(sig, [v["mean"] for v in g], color="k", lw=1.5, label="mean")
        if ref is not None:
            ax.axhline(ref, color="C3", lw=0.8, ls=":", label="truth")
        ax.set_xlabel("measurement error sigma [px]")
        ax.grid(alpha=0.3)

    f1 = Figure(figsize=(5.5, 4))
    a1 = f1.subplots()
    band(a1, "true_rmse_px")
    a1.set_ylabel("true RMSE [px] (eq. 3.26)")
    a1.set_title(f"Calibration error vs noise ({summaries[0]['n_trials']} trials per level)")
    a1.legend(loc="upper left")
    f1.tight_layout()
    f2 = Figure(figsize=(9, 6.5))
    axs = f2.subplots(2, 2)
    for ax, key, lab in zip(axs.ravel(), ("alpha_x_px", "alpha_y_px", "x0_px", "y0_px"),
                            ("(a) alpha_x [px]", "(b) alpha_y [px]", "(c) x0 [px]",
                             "(d) y0 [px]"), strict=True):
        band(ax, key, getattr(truth, key))
        half = 0.05 if key.startswith("alpha") else 0.25
        ref = getattr(truth, key)
        ax.plot(sig, ref + half * sig, "C3--", lw=0.8, label=f"seed 90 %: +-{half} sigma")
        ax.plot(sig, ref - half * sig, "C3--", lw=0.8)
        ax.set_ylabel(lab)
    axs[0, 0].legend(fontsize=7, loc="upper left")
    f2.tight_layout()
    return f1, f2
