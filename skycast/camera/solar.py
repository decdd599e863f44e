"""Solar position for calibration input (seed section 3.4.2), via pvlib's NREL SPA.

References
----------
Reda, I., Andreas, A. (2004). Solar position algorithm for solar radiation applications.
Solar Energy 76, 577-589. doi:10.1016/j.solener.2003.12.003
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.errors import BadInputError

__all__ = ["sun_position", "solar_hour_angle", "as_utc_index"]


def as_utc_index(times, *, source: str = "times") -> pd.DatetimeIndex:
    """A tz-aware UTC DatetimeIndex; naive input is refused (CONVENTIONS.md: UTC tz-aware)."""
    idx = pd.DatetimeIndex(pd.to_datetime(times))
    if idx.tz is None:
        raise BadInputError(source, "timestamps must be timezone-aware (UTC); got naive times")
    return idx.tz_convert("UTC")


def sun_position(times, latitude: float, longitude: float, altitude: float = 0.0, *,
                 refraction: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Topocentric solar zenith and azimuth [deg] (NREL SPA, seed section 3.4.2).

    Parameters
    ----------
    times : array_like of tz-aware datetimes, shape (n,)
    latitude, longitude : float
        Site [deg north, deg east].
    altitude : float
        Site altitude [m].
    refraction : bool
        Return the apparent (refraction-corrected) zenith, as the seed does.

    Returns
    -------
    zenith_deg, azimuth_deg : ndarray, shape (n,)
        Azimuth clockwise from north.
    """
    from pvlib.solarposition import get_solarposition

    idx = as_utc_index(times)
    sp = get_solarposition(idx, latitude, longitude, altitude=altitude, method="nrel_numpy")
    zen = sp["apparent_zenith"] if refraction else sp["zenith"]
    return zen.to_numpy(dtype=float), sp["azimuth"].to_numpy(dtype=float)


def solar_hour_angle(times, longitude: float) -> np.ndarray:
    """Solar hour angle H [deg] used by the per-day polynomial of eq. 3.19."""
    from pvlib.solarposition import equation_of_time_spencer71, hour_angle

    idx = as_utc_index(times)
    eot = equation_of_time_spencer71(idx.day_of_year.to_numpy())
    return np.asarray(hour_angle(idx, longitude, eot), dtype=float)
