"""A documented stochastic generator of multi-site GHI for the siting scale test.

The seed's study (appendix A) used one year of 3 s GHI at four sites on Lanai, Hawaii, under
trade-wind cumulus. That record is not public, so the scale test runs on a synthetic record with
the same shape (365 days x 28 800 samples x 4 sites = 10.5 million samples per site) built from
the following model, fully determined by ``seed``:

1. **Clear sky.** ``GHI_cs = 1098 cos(z) exp(-0.057 / cos(z))`` (Haurwitz 1945, as in
   :func:`pvlib.clearsky.haurwitz`), with the solar zenith ``z`` from
   :func:`pvlib.solarposition.ephemeris` every 60 s, interpolated linearly to the sampling step.
2. **Weather of the day.** Each day ``d`` draws, independently, a cloud fraction
   ``c_d ~ Beta(2, 3)`` scaled by a seasonal factor ``1 + 0.25 cos(2 pi (doy - 172) / 365)``
   (more trade cumulus in summer) and set to zero with probability 0.15 (clear days), a cloud
   speed ``U_d ~ Uniform(4, 12) m s-1`` along the trade-wind direction (from 60 deg), a cloud
   clear-sky index ``k_d ~ Uniform(0.2, 0.5)``, and an along-wind cloud length scale
   ``L_d ~ Uniform(300, 1500) m``.
3. **Frozen cloud field.** ``n_sites`` independent latent Gaussian fields ``F_l(s)`` along the
   wind coordinate ``s`` (spacing ``U_d * step_s``), each white noise filtered by an AR(1)
   recursion with correlation length ``L_d``, scaled to unit variance. Site ``j`` at time
   ``t`` reads ``G_j(t) = sum_l A_jl F_l(U_d t - x_j)`` where ``x_j`` is the site's position along
   the wind and ``A`` the Cholesky factor of the cross-wind correlation
   ``C_jl = exp(-|y_j - y_l| / 2000 m)``. Clouds thus pass over the sites in wind order, with
   correlation falling with cross-wind distance, and ramps at distant sites decorrelate.
4. **Clear-sky index.** With threshold ``theta_j = Phi^-1(1 - c_d) - b_j`` (``b_j`` a per-site
   cloudiness bias, positive for the orographic site), the index is
   ``k = 1 - (1 - k_d) * sigmoid((G - theta) / e_d) + 0.12 exp(-((G - theta + 0.15) / 0.1)^2)``
   with an edge softness ``e_d``, log-uniform in [0.08, 0.8], drawn per day: a soft cloud edge plus a cloud-enhancement bump just outside it (the edge brightening the
   seed mentions in section A.4). ``GHI = GHI_cs * k``.

Default sites mimic the geometry of the seed's table A.1 (four sites on Lanai: one inland
orographic site about 8 km north of the other three, two of which are about 1.1 km apart).

References
----------
Haurwitz B (1945). Insolation in relation to cloudiness and cloud density. J. Meteorol. 2,
154-166. Urquhart (2014), appendix A, table A.1 and section A.3.1.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr
from scipy.signal import lfilter
from scipy.special import expit, ndtri

from skycast.errors import BadInputError
from skycast.times import to_datetime64

__all__ = ["DEFAULT_SITES", "synthetic_ghi", "synthetic_day"]

# id: (east_m, north_m, cloudiness bias b_j); positions from table A.1 in a local frame (CL origin)
DEFAULT_SITES: dict[str, tuple[float, float, float]] = {
    "CC": (-1660.0, 8520.0, 0.25),
    "WW": (850.0, 820.0, 0.0),
    "CL": (0.0, 0.0, -0.05),
    "LO": (-1860.0, 2860.0, 0.10),
}

_WIND_FROM_DEG = 60.0
_CROSS_WIND_CORR_M = 2000.0


def _clear_sky(times: pd.DatetimeIndex, latitude: float, longitude: float) -> np.ndarray:
    import pvlib

    coarse = pd.date_range(times[0].floor("60s"), times[-1].ceil("60s"), freq="60s")
    sp = pvlib.solarposition.ephemeris(coarse, latitude, longitude)
    ghi = pvlib.clearsky.haurwitz(sp["apparent_zenith"])["ghi"].to_numpy()
    x = coarse.asi8.astype(np.float64)
    return np.interp(times.asi8.astype(np.float64), x, ghi)


def synthetic_day(
    day: int,
    *,
    start: str = "2010-06-01",
    step_s: float = 3.0,
    latitude: float = 20.8,
    longitude: float = -156.9,
    sites: dict[str, tuple[float, float, float]] | None = None,
    seed: int = 0,
) -> tuple[pd.DatetimeIndex, np.ndarray]:
    """GHI of one synthetic day at every site (see the module docstring for the model).

    Parameters
    ----------
    day : int
        Day number from ``start`` (0-based); the day's draws depend only on ``(seed, day)``.
    start : str
        First UTC date.
    step_s : float
        Sampling step [s]; must divide 86400.
    latitude, longitude : float
        Position used for the clear sky [deg].
    sites : dict, optional
        id -> (east_m, north_m, cloudiness bias); default :data:`DEFAULT_SITES`.
    seed : int

    Returns
    -------
    times : DatetimeIndex (n,), UTC
    ghi : array (n, n_sites) [W m-2]
    """
    sites = DEFAULT_SITES if sites is None else sites
    if (86400 / step_s) != int(86400 / step_s):
        raise BadInputError("step_s", f"{step_s} s does not divide a day")
    n = int(86400 / step_s)
    t0 = pd.Timestamp(start, tz="UTC") + pd.Timedelta(days=day)
    times = pd.date_range(t0, periods=n, freq=pd.Timedelta(seconds=step_s))
    ghi_cs = _clear_sky(times, latitude, longitude)
    rng = np.random.default_rng([seed, day])
    doy = times[0].day_of_year
    season = 1.0 + 0.25 * np.cos(2 * np.pi * (doy - 172) / 365.0)
    c = min(0.95, rng.beta(2.0, 3.0) * season)
    if rng.random() < 0.15:
        c = 0.0
    speed = rng.uniform(4.0, 12.0)
    k_cloud = rng.uniform(0.2, 0.5)
    length = rng.uniform(300.0, 1500.0)
    edge = float(np.exp(rng.uniform(np.log(0.08), np.log(0.8))))
    ids = list(sites)
    pos = np.array([sites[s][:2] for s in ids], dtype=float)
    bias = np.array([sites[s][2] for s in ids], dtype=float)
    # wind blows towards (from + 180): along-wind coordinate x, cross-wind y
    toward = np.deg2rad(_WIND_FROM_DEG + 180.0)
    e_along = np.array([np.sin(toward), np.cos(toward)])
    e_cross = np.array([np.cos(toward), -np.sin(toward)])
    x = pos @ e_along
    y = pos @ e_cross
    corr = np.exp(-np.abs(y[:, None] - y[None, :]) / _CROSS_WIND_CORR_M)
    A = np.linalg.cholesky(corr + 1e-9 * np.eye(len(ids)))
    ds = speed * step_s
    shift = np.round((x - x.min()) / ds).astype(int)  # upwind sites read later cells
    m = n + int(shift.max()) + 1
    a = np.exp(-ds / length)
    noise = rng.standard_normal((len(ids), m))
    latent = lfilter([1.0 - a], [1.0, -a], noise, axis=1)
    latent /= latent.std(axis=1, keepdims=True)
    ghi = np.empty((n, len(ids)))
    if c <= 0.0:
        ghi[:] = ghi_cs[:, None]
        return times, ghi
    theta0 = ndtri(1.0 - c)
    offset = int(shift.max())
    for j in range(len(ids)):
        # cell index read by site j at sample i: site further downwind (larger x) sees a cloud
        # later, i.e. reads an earlier cell of the frozen field
        start_cell = offset - shift[j]
        g = A[j] @ latent[:, start_cell:start_cell + n]
        d = g - (theta0 - bias[j])
        k = 1.0 - (1.0 - k_cloud) * expit(d / edge) + 0.12 * np.exp(-(((d + 0.15) / 0.1) ** 2))
        ghi[:, j] = ghi_cs * k
    return times, ghi


def synthetic_ghi(
    *,
    days: int = 365,
    start: str = "2010-06-01",
    step_s: float = 3.0,
    latitude: float = 20.8,
    longitude: float = -156.9,
    sites: dict[str, tuple[float, float, float]] | None = None,
    seed: int = 0,
    chunk_days: int = 8,
) -> xr.Dataset:
    """A lazy (Dask-backed) synthetic GHI record, one chunk per ``chunk_days`` days.

    Returns
    -------
    xr.Dataset
        Variable ``ghi`` (time, station) [W m-2] with CF attributes, station coordinates
        ``east_m``/``north_m``, time UTC. Nothing is computed until the data are used.
    """
    import dask
    import dask.array as da

    sites = DEFAULT_SITES if sites is None else sites
    n_day = int(86400 / step_s)
    kw = dict(start=start, step_s=step_s, latitude=latitude, longitude=longitude, sites=sites,
              seed=seed)

    def _block(d0: int, d1: int) -> np.ndarray:
        return np.concatenate([synthetic_day(d, **kw)[1] for d in range(d0, d1)], axis=0)

    blocks = []
    for d0 in range(0, days, chunk_days):
        d1 = min(days, d0 + chunk_days)
        blocks.append(da.from_delayed(dask.delayed(_block)(d0, d1),
                                      shape=((d1 - d0) * n_day, len(sites)), dtype=float))
    data = da.concatenate(blocks, axis=0)
    times = pd.date_range(pd.Timestamp(start, tz="UTC"), periods=days * n_day,
                          freq=pd.Timedelta(seconds=step_s))
    ids = list(sites)
    ds = xr.Dataset(
        {"ghi": (("time", "station"), data, {
            "units": "W m-2", "long_name": "synthetic global horizontal irradiance",
            "standard_name": "surface_downwelling_shortwave_flux_in_air"})},
        coords={"time": to_datetime64(times, source="synthetic times"), "station": ids,
                "east_m": ("station", [sites[s][0] for s in ids], {"units": "m"}),
                "north_m": ("station", [sites[s][1] for s in ids], {"units": "m"})},
        attrs={"source": "skycast.siting.synthetic", "seed": seed},
    )
    ds["time"].attrs["timezone"] = "UTC"
    return ds
