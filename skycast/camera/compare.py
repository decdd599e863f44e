"""Compare two camera models over the sky (the seed's "true" error, section 3.6.3).

The calibration residual (eq. 3.25) measures how well a model fits the detections; the error
that matters downstream is how far the fitted model puts a sky direction from where the true
camera images it. With a known truth (the synthetic twin, the Monte Carlo experiment) this is
the pixel distance between both models' projections of the same directions.
"""

from __future__ import annotations

import numpy as np

from skycast.camera.model import CameraModel

__all__ = ["model_difference_px"]


def model_difference_px(fitted: CameraModel, truth: CameraModel, zenith_deg=None,
                        azimuth_deg=None, *, max_zenith_deg: float = 80.0,
                        step_deg: float = 2.0) -> dict[str, float]:
    """Pixel distance between two models' images of the same sky directions.

    Parameters
    ----------
    fitted, truth : CameraModel
    zenith_deg, azimuth_deg : array_like [deg], optional
        Directions to compare (e.g. the sun track); default a grid of the sky up to
        ``max_zenith_deg`` with ``step_deg`` spacing.
    max_zenith_deg, step_deg : float [deg]
        The default grid.

    Returns
    -------
    dict
        ``rmse_px``, ``mae_px``, ``p95_px``, ``max_px`` over the directions both models image,
        and ``n`` (their number).
    """
    if zenith_deg is None:
        z, a = np.meshgrid(np.arange(0.0, max_zenith_deg + 1e-9, step_deg),
                           np.arange(0.0, 360.0, step_deg), indexing="ij")
        zenith_deg, azimuth_deg = z.ravel(), a.ravel()
    z = np.asarray(zenith_deg, float)
    a = np.asarray(azimuth_deg, float)
    xf, yf = fitted.project(z, a)
    xt, yt = truth.project(z, a)
    d = np.hypot(np.asarray(xf) - xt, np.asarray(yf) - yt)
    d = d[np.isfinite(d)]
    if d.size == 0:
        nan = float("nan")
        return {"rmse_px": nan, "mae_px": nan, "p95_px": nan, "max_px": nan, "n": 0}
    return {"rmse_px": float(np.sqrt(np.mean(d**2))), "mae_px": float(np.mean(d)),
            "p95_px": float(np.percentile(d, 95)), "max_px": float(d.max()), "n": int(d.size)}
