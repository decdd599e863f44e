"""Comparison of stereo heights with a ceilometer, as in the seed's table 5.1.

Table 5.1 gives, per image pair, the ceilometer's mean, P20 and P80 over a +-10 minute window
about the image time, the imager's P50, P20 and P80, and the bias P50 - mean; the text
summarises the mean difference and the root mean square difference (RMSD) of P50 against the
ceilometer mean, and of the two P20s and the two P80s (section 5.4).

Differences to the seed, stated: the seed's ceilometer mean is backscatter-weighted over a
filtered time-height profile; cloud-base records (what ARM ``ceil`` and CL31 messages report)
carry no backscatter at the base, so the mean here is the plain mean of every reported base
(all layers) in the window. Ceilometer heights are above the instrument; ``height_offset_m``
(the instrument's height above the reference camera) puts them on the imager's datum.

The seed's summary (without lowsparse-07): mean differences 136 m (P50 - mean), 285 m (P20),
208 m (P80), which :func:`table_summary` reproduces from the table's rows; the text's RMSDs
(215, 369 and 125 m) do not follow from the table (an RMSD of 125 m below a mean difference of
208 m is impossible), so tests pin the mean differences only.

References
----------
Urquhart, B. (2014), section 5.4 and table 5.1.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr

from skycast.times import to_utc

__all__ = ["ceilometer_window_stats", "comparison_table", "table_summary"]


def ceilometer_window_stats(ceil: xr.Dataset, times, *, window_s: float = 600.0,
                            height_offset_m: float = 0.0) -> pd.DataFrame:
    """Ceilometer mean, P20, P80 [m] of every base within +-``window_s`` of each time.

    Parameters
    ----------
    ceil : Dataset in the layout of :mod:`skycast.storage.ceilometer` (time, layer).
    times : UTC times of the images.
    window_s : half width of the window [s] (the seed's 10 minutes).
    height_offset_m : added to the ceilometer heights (instrument above the reference camera).

    Returns
    -------
    DataFrame indexed by time: ``ceil_mean_m``, ``ceil_p20_m``, ``ceil_p80_m``, ``ceil_n``.
    """
    idx = to_utc(times, source="image times", timezone="UTC")
    ct = to_utc(ceil["time"].values, source="ceilometer times", timezone="UTC")
    h = np.asarray(ceil["cloud_base_height"].values, float)
    if h.ndim == 1:
        h = h[:, None]
    rows = []
    for t in idx:
        sel = np.abs((ct - t).total_seconds()) <= window_s
        v = h[sel].ravel()
        v = v[np.isfinite(v)] + height_offset_m
        if v.size:
            p20, p80 = np.percentile(v, [20, 80])
            rows.append((float(v.mean()), float(p20), float(p80), int(v.size)))
        else:
            rows.append((np.nan, np.nan, np.nan, 0))
    return pd.DataFrame(rows, index=idx, columns=["ceil_mean_m", "ceil_p20_m", "ceil_p80_m",
                                                  "ceil_n"])


def comparison_table(imager: pd.DataFrame, ceil: xr.Dataset, *, window_s: float = 600.0,
                     height_offset_m: float = 0.0) -> pd.DataFrame:
    """Table 5.1 for any set of images: ceilometer and imager statistics side by side.

    Parameters
    ----------
    imager : DataFrame indexed by UTC time with ``height_p20_m``, ``height_p50_m``,
        ``height_p80_m`` (the height product's variables)
    ceil : ceilometer dataset (:mod:`skycast.storage.ceilometer`)

    Returns
    -------
    DataFrame: ``ceil_mean_m, ceil_p20_m, ceil_p80_m, usi_p50_m, usi_p20_m, usi_p80_m,
    bias_m`` (= P50 - mean) and ``ceil_n``.
    """
    idx = to_utc(imager.index, source="imager times", timezone="UTC")
    stats = ceilometer_window_stats(ceil, idx, window_s=window_s,
                                    height_offset_m=height_offset_m)
    out = stats[["ceil_mean_m", "ceil_p20_m", "ceil_p80_m"]].copy()
    out["usi_p50_m"] = imager["height_p50_m"].to_numpy(float)
    out["usi_p20_m"] = imager["height_p20_m"].to_numpy(float)
    out["usi_p80_m"] = imager["height_p80_m"].to_numpy(float)
    out["bias_m"] = out["usi_p50_m"] - out["ceil_mean_m"]
    out["ceil_n"] = stats["ceil_n"]
    return out


def table_summary(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Mean difference and RMSD [m] of P50 - mean, P20 - P20 and P80 - P80 (section 5.4).

    Rows with a missing value in a pair are left out of that pair's statistics.
    """
    out = {}
    for name, a, b in (("p50_minus_mean", "usi_p50_m", "ceil_mean_m"),
                       ("p20", "usi_p20_m", "ceil_p20_m"), ("p80", "usi_p80_m", "ceil_p80_m")):
        d = (table[a] - table[b]).to_numpy(float)
        d = d[np.isfinite(d)]
        out[name] = {"mean_m": float(d.mean()) if d.size else np.nan,
                     "rmsd_m": float(np.sqrt(np.mean(d * d))) if d.size else np.nan,
                     "n": int(d.size)}
    return out
