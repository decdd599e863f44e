"""Cloud motion methods behind one registry: ``get_method(name)(map0, map1, dt_s, ...)``.

Contract of every registered method::

    estimate = get_method(name)(map0, map1, dt_s, *, spacing_m, **options)

- ``map0``, ``map1``: float cloud maps (rows, cols) on the same
  :class:`skycast.motion.cloudmap.CloudMapGrid` (rows along north, columns along east; NaN
  outside the view), ``map0`` the earlier; any field whose texture moves with the clouds
  (red-blue ratio, cloud class as float).
- ``dt_s``: time from ``map0`` to ``map1`` [s] (> 0); ``spacing_m``: grid spacing [m].
- Returns a :class:`MotionEstimate`: the representative velocity ``(u_ms, v_ms)`` = (u east,
  v north) [m s-1] at the map's layer height, ``n_vectors`` (vectors or textured cells behind
  it), ``flags`` (:data:`skycast.motion.qc.FLAGS`; 1: no usable vector), the dense field
  ``field_ms`` (2, rows, cols) [m s-1] (None for block matching) and, for NCC, the raw tile
  vectors with their level-1 flags.

Velocities scale with the assumed layer height: a map built at height H of clouds at H' moves
at ``(H / H') * (u, v)``; :func:`skycast.motion.layers.rescale` converts.

Registered methods (measured skill in ``docs/MOTION.md``):

- ``ncc``: the seed's tiles and search window (section 4.3) with level-1 QC (table 4.1);
- ``dis``: OpenCV dense inverse search; ``farneback``: OpenCV Farneback;
- ``pysteps-lucaskanade``, ``pysteps-vet``, ``pysteps-proesmans``, ``pysteps-darts``: pySTEPS'
  motion methods (optional dependency ``pysteps``).

:data:`DEFAULT_METHOD` is the method with the best measured skill on the twin (docs/MOTION.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from skycast.motion import flow as _flow
from skycast.motion.cloudmap import smooth_map
from skycast.motion.ncc import TileVectors, ncc_vectors
from skycast.motion.qc import L1Result, level1
from skycast.registry import Registry

__all__ = ["METHODS", "MotionEstimate", "get_method", "method_names", "DEFAULT_METHOD"]

METHODS: Registry[Callable[..., MotionEstimate]] = Registry("motion", "cloud motion method")

DEFAULT_METHOD = "dis"
"""Chosen by measured skill (docs/MOTION.md: twin speed/direction errors and advection skill)."""


@dataclass(frozen=True)
class MotionEstimate:
    """One motion estimate for an image pair (see the module docstring)."""

    method: str
    u_ms: float
    v_ms: float
    n_vectors: int
    flags: int
    dt_s: float
    spacing_m: float
    field_ms: np.ndarray | None = None
    vectors: TileVectors | None = None
    level1: L1Result | None = None

    @property
    def speed_ms(self) -> float:
        return float(np.hypot(self.u_ms, self.v_ms))

    def velocity_for_advection(self):
        """The dense field when there is one, else the representative (u, v)."""
        if self.field_ms is not None:
            return self.field_ms
        return np.array([self.u_ms, self.v_ms], dtype=float)


@METHODS.register("ncc")
def motion_ncc(map0, map1, dt_s: float, *, spacing_m: float, tile_px: int = 16,
               step_px: int | None = 8, max_speed_ms: float = 40.0,
               min_corr: float = 0.8, min_texture: float = 0.08,
               smooth_cells: float = 1.0) -> MotionEstimate:
    """Seed section 4.3: NCC of tiles in a speed-bounded search window, level-1 QC of table 4.1.

    Both maps are first smoothed by a Gaussian of ``smooth_cells`` (NaN-aware,
    :func:`skycast.motion.cloudmap.smooth_map`): on the twin, unsmoothed maps' resampling noise
    kept the median tile correlation near 0.55, below the table's 0.8, so that only a handful
    of vectors passed; with one cell it is 0.75 and about a hundred pass (docs/MOTION.md).
    Tiles overlap by half (``step_px`` 8 of 16).
    """
    if smooth_cells > 0:
        map0, map1 = smooth_map(map0, smooth_cells), smooth_map(map1, smooth_cells)
    vec = ncc_vectors(map0, map1, dt_s, spacing_m=spacing_m, tile_px=tile_px, step_px=step_px,
                      max_speed_ms=max_speed_ms, min_texture=min_texture)
    l1 = level1(vec, min_corr=min_corr)
    return MotionEstimate("ncc", l1.u_ms, l1.v_ms, l1.n_kept, l1.flags, float(dt_s),
                          float(spacing_m), None, vec, l1)


def _dense(name: str, fn: Callable[..., np.ndarray]):
    def prepare(cloud_map, *, smooth_cells: float = 1.0,
                highpass_cells: float = 16.0) -> np.ndarray:
        """The map as the flow sees it: smoothed by ``smooth_cells``, high-passed by
        subtracting a ``highpass_cells`` Gaussian background."""
        x = np.asarray(cloud_map, dtype=np.float32)
        if smooth_cells > 0:
            x = smooth_map(x, smooth_cells)
        if highpass_cells > 0:  # the clear-sky gradient does not move with the clouds
            x = x - smooth_map(x, highpass_cells)
        return x

    def method(map0, map1, dt_s: float, *, spacing_m: float, smooth_cells: float = 1.0,
               highpass_cells: float = 16.0, prepared: tuple | None = None,
               **options) -> MotionEstimate:
        if prepared is not None:  # both maps through ``prepare`` with these cells already
            a, b = prepared
        else:
            a = prepare(map0, smooth_cells=smooth_cells, highpass_cells=highpass_cells)
            b = prepare(map1, smooth_cells=smooth_cells, highpass_cells=highpass_cells)
        disp = fn(a, b, **options)
        vel = _flow.field_to_velocity(disp, dt_s, spacing_m)
        u, v, n = _flow.representative_velocity(vel, np.asarray(map0, dtype=np.float32))
        flags = 0 if n > 0 and np.isfinite(u) else 1
        return MotionEstimate(name, u, v, n, flags, float(dt_s), float(spacing_m), vel)

    method.__name__ = f"motion_{name.replace('-', '_')}"
    method.__doc__ = (f"Dense {name} flow on maps smoothed by ``smooth_cells`` and high-passed "
                      "by subtracting a ``highpass_cells`` Gaussian background; the pair's "
                      "vector is the median over textured cells away from the view's rim. "
                      "``prepared``: the two maps already through ``method.prepare`` (a "
                      "sequence maps each image once, not once per pair).")
    method.prepare = prepare
    return method


METHODS.add("dis", _dense("dis", _flow.dis_flow),
            doc="OpenCV dense inverse search optical flow (Kroeger et al. 2016)")
METHODS.add("farneback", _dense("farneback", _flow.farneback_flow),
            doc="OpenCV Farneback polynomial-expansion optical flow (Farneback 2003)")
for _m, _doc in (("lucaskanade", "pySTEPS Lucas-Kanade features interpolated to a dense field"),
                 ("vet", "pySTEPS variational echo tracking (Laroche and Zawadzki 1995)"),
                 ("proesmans", "pySTEPS anisotropic diffusion optical flow (Proesmans 1994)"),
                 ("darts", "pySTEPS DARTS spectral motion (Ruzanski et al. 2011)")):
    METHODS.add(f"pysteps-{_m}",
                _dense(f"pysteps-{_m}", lambda a, b, _m=_m, **kw: _flow.pysteps_flow(
                    a, b, method=_m, **kw)), doc=_doc)


def get_method(name: str) -> Callable[..., MotionEstimate]:
    """The motion method registered under ``name`` (UnknownMethodError lists the valid ones)."""
    return METHODS.get(name)


def method_names() -> list[str]:
    """Names of the registered motion methods."""
    return METHODS.names()
