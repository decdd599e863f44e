"""The state of a twin scene at a given time: sun, clear-sky irradiance, cloud layers.

:class:`TwinWorld` is built once per scene (it synthesises the cloud fields, which costs about
0.1 s per layer at 1024^2) and then evaluated at any UTC time; everything is deterministic given
the scene (its ``seed`` and the layer seeds), so days can be generated in parallel processes and
still agree where they meet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from skycast.times import to_utc
from skycast.twin.clouds import LayerField, LayerSnapshot, PointSnapshot
from skycast.twin.scene import TwinScene

__all__ = ["CLOUD_EPOCH", "SkyState", "TwinWorld", "daylight_times"]

CLOUD_EPOCH = pd.Timestamp("2020-01-01T00:00:00Z")
"""Reference time of the cloud fields' advection and evolution (t = 0)."""


@dataclass(frozen=True)
class SkyState:
    """Everything the renderers need about one instant.

    Attributes
    ----------
    time : pandas.Timestamp (UTC)
    sun_zenith_deg, sun_azimuth_deg : float
        Apparent solar position [deg] (pvlib SPA).
    ghi, dni, dhi : float
        Clear-sky irradiance [W m-2] (pvlib Ineichen-Perez, the scene's Linke turbidity).
    layers : tuple of LayerSnapshot
        Cloud layers, lowest base first.
    """

    time: pd.Timestamp
    sun_zenith_deg: float
    sun_azimuth_deg: float
    ghi: float
    dni: float
    dhi: float
    layers: tuple[LayerSnapshot | PointSnapshot, ...]

    @property
    def sun_up(self) -> bool:
        return self.sun_zenith_deg < 90.0


class TwinWorld:
    """Cloud fields, sun and clear sky of one scene.

    Parameters
    ----------
    scene : TwinScene
    """

    def __init__(self, scene: TwinScene):
        self.scene = scene
        layers = sorted(scene.layers, key=lambda lay: lay.base_height_m)
        self.fields = tuple(LayerField(lay, scene.seed) for lay in layers)
        import pvlib

        s = scene.site
        self.location = pvlib.location.Location(s.latitude, s.longitude, "UTC", s.altitude_m)

    def solar_and_clearsky(self, times) -> pd.DataFrame:
        """Apparent zenith/azimuth [deg] and clear-sky GHI/DNI/DHI [W m-2] at ``times``."""
        from skycast.camera.solar import sun_position

        idx = to_utc(times)
        s = self.scene.site
        zen, az = sun_position(idx, s.latitude, s.longitude, s.altitude_m)
        sp = pd.DataFrame({"apparent_zenith": zen, "apparent_elevation": 90.0 - zen,
                           "azimuth": az}, index=idx)
        cs = self.location.get_clearsky(
            idx, model="ineichen", linke_turbidity=self.scene.aerosol.linke_turbidity,
            solar_position=sp,
        )
        out = pd.DataFrame(
            {"sun_zenith_deg": sp["apparent_zenith"], "sun_azimuth_deg": sp["azimuth"]},
            index=idx,
        )
        return out.join(cs[["ghi", "dni", "dhi"]])

    def layer_snapshots(self, time, *, points: bool = False
                        ) -> tuple[LayerSnapshot | PointSnapshot, ...]:
        """The layers at one time; ``points``: as :class:`~skycast.twin.clouds.PointSnapshot`
        (the same values, evaluated only where sampled: records at a few ground points)."""
        t_s = (pd.Timestamp(time) - CLOUD_EPOCH).total_seconds()
        if points:
            return tuple(f.point_snapshot(t_s) for f in self.fields)
        return tuple(f.snapshot(t_s) for f in self.fields)

    def state(self, time, *, solar: pd.Series | None = None, points: bool = False
              ) -> SkyState:
        """The :class:`SkyState` at one UTC time (``solar``: a precomputed row, optional;
        ``points``: layers as point snapshots, :meth:`layer_snapshots`)."""
        t = to_utc(time)[0]
        row = self.solar_and_clearsky([t]).iloc[0] if solar is None else solar
        return SkyState(
            time=t,
            sun_zenith_deg=float(row["sun_zenith_deg"]),
            sun_azimuth_deg=float(row["sun_azimuth_deg"]),
            ghi=float(row["ghi"]),
            dni=float(row["dni"]),
            dhi=float(row["dhi"]),
            layers=self.layer_snapshots(t, points=points),
        )

    def daylight_times(self, day) -> pd.DatetimeIndex:
        """Scene cadence times of one UTC day (see :func:`daylight_times`)."""
        return daylight_times(self.scene, day)


def daylight_times(scene: TwinScene, day) -> pd.DatetimeIndex:
    """Scene cadence times of one UTC day within its window, sun above the minimum elevation."""
    from skycast.camera.solar import sun_position

    s = scene.site
    d0 = to_utc(day, source="day", timezone="UTC")[0].normalize()  # a UTC day label
    start = d0 + pd.Timedelta(hours=scene.start_hour_utc)
    n = int(np.floor(scene.hours * 3600.0 / scene.cadence_s)) + 1
    idx = start + pd.to_timedelta(np.arange(n) * scene.cadence_s, unit="s")
    idx = idx[idx < start + pd.Timedelta(days=1)]
    zen, _ = sun_position(idx, s.latitude, s.longitude, s.altitude_m)
    keep = (90.0 - zen) >= scene.min_sun_elevation_deg
    return pd.DatetimeIndex(idx[keep])
