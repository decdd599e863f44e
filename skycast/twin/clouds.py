"""Cloud layers of the twin: spectrally synthesised k^-5/3 random fields.

Liquid-water-path fields of stratocumulus follow a power spectrum close to k^-5/3 over
0.1-100 km (Cahalan and Snider 1989). Each layer holds two independent periodic Gaussian fields
A and B with that spectrum (flattened below the layer's outer scale); the layer's field at time t

    g(x, y, t) = cos(phi) A(x - u t, y - v t) + sin(phi) B(x - u t, y - v t),
    phi = (pi / 2) t / T_evol

is again a unit-variance Gaussian field with the same spectrum, frozen-advected at (u, v) while
its shape changes slowly (it is independent of the start after T_evol). Thresholding g at the
(1 - cover) quantile of the normal distribution gives the wanted cover fraction at every time;
the optical depth rises from 0 at the edge toward the core value,

    tau = tau_core (1 - exp(-(g - g_thr) / w)),   g > g_thr,

so edges are thin and cores thick (seed section 4.2.1: thin cloud between sky and thick cloud),
times a log-normal factor ``exp(s h - s^2 / 2)`` from the orthogonal field
``h = -sin(phi) A + cos(phi) B`` (independent of g, same spectrum), so that core depths vary.

References
----------
Cahalan, R. F. and Snider, J. B. (1989), Marine stratocumulus structure, Remote Sens. Environ.
28, 95-107, doi:10.1016/0034-4257(89)90108-X.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.ndimage import map_coordinates
from scipy.special import ndtri

from skycast.twin.scene import CloudLayer

__all__ = [
    "synthesize_field",
    "LayerField",
    "LayerSnapshot",
    "PointSnapshot",
    "cloud_transmissivity",
]


def synthesize_field(
    n: int, spacing_m: float, outer_scale_m: float, *, slope: float = -5.0 / 3.0,
    inner_scale_m: float = 0.0, seed: int = 0
) -> np.ndarray:
    """A periodic zero-mean unit-variance Gaussian random field with a power-law spectrum.

    The isotropic 2-D power spectrum is ``(k^2 + k0^2)^((slope - 1) / 2)`` with
    ``k0 = 1 / outer_scale_m``, so that the 1-D (radially integrated) spectrum falls as
    ``k^slope`` above ``k0`` and is flat below it.

    Parameters
    ----------
    n : int
        Grid size; the field is (n, n).
    spacing_m : float
        Grid spacing [m].
    outer_scale_m : float
        Outer scale [m], the size of the largest cloud structures.
    slope : float
        Slope of the 1-D spectrum (-5/3 after Cahalan and Snider 1989).
    inner_scale_m : float
        Scale [m] below which the spectrum rolls off as ``exp(-(2 pi k l)^2 / 2)`` (a Gaussian
        smoothing of width ``l``): cumulus are smooth, compact cells at scales below a few
        hundred metres, which a pure power law over-fragments; 0 keeps the pure power law.
    seed : int
        Seed of the random generator.

    Returns
    -------
    ndarray, float32, shape (n, n)
    """
    rng = np.random.default_rng(seed)
    white = rng.standard_normal((n, n))
    spec = np.fft.rfft2(white)
    ky = np.fft.fftfreq(n, d=spacing_m)[:, None]
    kx = np.fft.rfftfreq(n, d=spacing_m)[None, :]
    k0 = 1.0 / outer_scale_m
    power = (kx**2 + ky**2 + k0**2) ** ((slope - 1.0) / 2.0)
    if inner_scale_m > 0:
        power = power * np.exp(-((2.0 * np.pi * inner_scale_m) ** 2) * (kx**2 + ky**2))
    power[0, 0] = 0.0
    f = np.fft.irfft2(spec * np.sqrt(power), s=(n, n))
    f -= f.mean()
    f /= f.std()
    return f.astype(np.float32)


def cloud_transmissivity(tau: np.ndarray | float, *, asymmetry: float = 0.85) -> np.ndarray:
    """Diffuse transmissivity of a conservatively scattering cloud (two-stream).

    ``T = 1 / (1 + 3/4 (1 - g) tau)``; with g = 0.85 a cloud of tau = 12 transmits 0.43, the
    modal cloudy clear-sky index of seed section 6.3.1 (figure 6.9, peak near 0.4-0.45).

    References
    ----------
    Bohren, C. F. (1987), Multiple scattering of light and some of its observable consequences,
    Am. J. Phys. 55, 524-533, doi:10.1119/1.15109.
    """
    return 1.0 / (1.0 + 0.75 * (1.0 - asymmetry) * np.asarray(tau))


@dataclass(frozen=True)
class LayerSnapshot:
    """A layer at one time: optical depth on its periodic grid in the ground frame."""

    layer: CloudLayer
    time_s: float
    tau: np.ndarray  # (n, n) float32, rows = north, cols = east
    offset_m: tuple[float, float]  # (east, north) of grid origin at this time (advection)

    @property
    def cover_fraction(self) -> float:
        """Fraction of the layer's area with tau > 0 at this time."""
        return float(np.mean(self.tau > 0))

    @cached_property
    def pyramid(self) -> list[np.ndarray]:
        """Box-averaged copies of ``tau`` at 2x, 4x, ... the grid spacing (level 0: ``tau``)."""
        levels = [self.tau]
        a = self.tau
        while a.shape[0] >= 32 and a.shape[0] % 2 == 0:
            n = a.shape[0] // 2
            a = a.reshape(n, 2, n, 2).mean(axis=(1, 3), dtype=np.float32)
            levels.append(a)
        return levels

    def sample(self, east_m: np.ndarray, north_m: np.ndarray, *,
               footprint_m: np.ndarray | None = None) -> np.ndarray:
        """Optical depth at ground-frame positions (bilinear, periodic) [1].

        Parameters
        ----------
        east_m, north_m : ndarray
            Positions on the layer plane in the site ENU frame [m], any (same) shape.
        footprint_m : ndarray, optional
            Size of the area each sample stands for [m] (e.g. a pixel's footprint on the
            layer). Where it exceeds the grid spacing the value is taken from the box-averaged
            level of :attr:`pyramid` whose spacing is closest below it (anti-aliasing toward
            the horizon); None: point samples of the full-resolution field.
        """
        d = self.layer.grid_spacing_m
        e = np.asarray(east_m, dtype=np.float64)
        nn = np.asarray(north_m, dtype=np.float64)
        col = ((e - self.offset_m[0]) / d).ravel()
        row = ((nn - self.offset_m[1]) / d).ravel()
        if footprint_m is None:
            out = map_coordinates(self.tau, [row, col], order=1, mode="grid-wrap",
                                  prefilter=False, output=np.float32)
            return out.reshape(e.shape)
        else:
            fp = np.broadcast_to(np.asarray(footprint_m, dtype=np.float64), e.shape).ravel()
            with np.errstate(divide="ignore", invalid="ignore"):
                lev = np.floor(np.log2(np.maximum(fp / d, 1.0)))
            lev = np.clip(np.nan_to_num(lev), 0, len(self.pyramid) - 1).astype(np.int64)
        out = np.empty(col.shape, dtype=np.float32)
        for k in range(int(lev.max()) + 1):
            m = lev == k
            if not m.any():
                continue
            f = 2.0**k
            # level-k cell centres sit at (2^k - 1) / 2 in level-0 index units
            out[m] = map_coordinates(
                self.pyramid[k], [(row[m] - (f - 1) / 2) / f, (col[m] - (f - 1) / 2) / f],
                order=1, mode="grid-wrap", prefilter=False, output=np.float32,
            )
        return out.reshape(e.shape)


@dataclass
class LayerField:
    """The evolving field of one :class:`~skycast.twin.scene.CloudLayer`.

    Parameters
    ----------
    layer : CloudLayer
    scene_seed : int
        Combined with ``layer.seed`` so that scenes differ.
    """

    layer: CloudLayer
    scene_seed: int = 0
    _a: np.ndarray = field(init=False, repr=False)
    _b: np.ndarray = field(init=False, repr=False)
    _ha: np.ndarray = field(init=False, repr=False)
    _hb: np.ndarray = field(init=False, repr=False)
    _frag_cache: dict[int, np.ndarray] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        lay = self.layer
        base = np.random.SeedSequence([self.scene_seed, lay.seed, 5_3])
        sa, sb = (int(s.generate_state(1)[0]) for s in base.spawn(2))
        args = (lay.grid_size, lay.grid_spacing_m, lay.texture_scale_m)
        kw = {"slope": lay.spectral_slope, "inner_scale_m": lay.inner_scale_m}
        self._a = synthesize_field(*args, seed=sa, **kw)
        self._b = synthesize_field(*args, seed=sb, **kw)
        if lay.inner_scale_m > 0:
            # the optical-depth texture inside the cells keeps the full power law: the same
            # large scales as the cell field (same seeds), plus the small-scale turbulence
            kw_h = {"slope": lay.spectral_slope}
            self._ha = synthesize_field(*args, seed=sa, **kw_h)
            self._hb = synthesize_field(*args, seed=sb, **kw_h)
            f = lay.small_scale_fraction
            if f > 0:  # rough edges and small fragments beside the smooth cells
                for name, rough in (("_a", self._ha), ("_b", self._hb)):
                    mix = np.sqrt(1.0 - f) * getattr(self, name) + np.sqrt(f) * rough
                    setattr(self, name, ((mix - mix.mean()) / mix.std()).astype(np.float32))
        else:
            self._ha, self._hb = self._a, self._b

    @property
    def threshold(self) -> float:
        """Threshold of the unit Gaussian field that gives the layer's cover fraction."""
        c = self.layer.cover_fraction
        if c <= 0:
            return np.inf
        if c >= 1:
            return -np.inf
        return float(ndtri(1.0 - c))

    def gaussian(self, time_s: float) -> np.ndarray:
        """The unit-variance field g on the layer grid at ``time_s`` (seconds since t0).

        With the layer's :class:`~skycast.twin.scene.CloudFragments` (share ``s``),
        ``g = sqrt(1 - s) g_slow + sqrt(s) g_frag``: ``g_frag`` is a chain of independent
        fields ``F_k`` (outer scale ``outer_scale_m``), ``cos(psi) F_k + sin(psi) F_k+1`` with
        ``k = floor(t / T_f)`` and ``psi = (pi / 2) (t - k T_f) / T_f``, so a cell lives about
        ``T_f`` and never comes back (a single rotating pair would repeat every ``4 T_f``).
        Both parts are unit-variance Gaussian fields, so the cover fraction stays exact.
        """
        return self._gaussian_at(time_s, None)

    def _gaussian_at(self, time_s: float, nodes: np.ndarray | None) -> np.ndarray:
        """:meth:`gaussian` on the whole grid (``nodes`` None) or at the flat grid indices
        ``nodes`` only (the same arithmetic element by element, so the same values)."""
        def at(a: np.ndarray) -> np.ndarray:
            return a if nodes is None else a.ravel()[nodes]

        phi = 0.5 * np.pi * time_s / self.layer.evolution_timescale_s
        g = np.cos(phi) * at(self._a) + np.sin(phi) * at(self._b)
        frag = self.layer.fragments
        if frag is not None:
            k = int(np.floor(time_s / frag.lifetime_s))
            psi = 0.5 * np.pi * (time_s - k * frag.lifetime_s) / frag.lifetime_s
            f = (np.cos(psi) * at(self._fragment_field(k))
                 + np.sin(psi) * at(self._fragment_field(k + 1)))
            g = np.sqrt(1.0 - frag.share) * g + np.sqrt(frag.share) * f
        return g.astype(np.float32)

    def _fragment_field(self, k: int) -> np.ndarray:
        """The ``k``-th independent fragment field (seeded by ``k``; the last four cached)."""
        cache = self._frag_cache
        if k not in cache:
            lay = self.layer
            ss = np.random.SeedSequence([self.scene_seed, lay.seed, 7_7, k % (2**32)])
            cache[k] = synthesize_field(lay.grid_size, lay.grid_spacing_m,
                                        lay.fragments.outer_scale_m, slope=lay.spectral_slope,
                                        seed=int(ss.generate_state(1)[0]))
            while len(cache) > 4:
                cache.pop(next(iter(cache)))
        return cache[k]

    def snapshot(self, time_s: float) -> LayerSnapshot:
        """Optical depth of the layer at ``time_s`` seconds after the scene's reference time."""
        u, v = self.layer.velocity_ms
        return LayerSnapshot(self.layer, float(time_s), self._tau_at(time_s, None),
                             (u * time_s, v * time_s))

    def point_snapshot(self, time_s: float) -> PointSnapshot:
        """The snapshot at ``time_s`` evaluated only where it is sampled: the same values as
        :meth:`snapshot` at a few ground points (stations, plants, ceilometers) without the
        whole grid (:class:`PointSnapshot`)."""
        return PointSnapshot(self, float(time_s))

    def cover_fraction_at(self, time_s: float) -> float:
        """``snapshot(time_s).cover_fraction`` (the share of the grid with tau > 0) without
        the optical depth's transcendentals where they cannot decide it: tau is a product of
        factors each non-decreasing in the thresholded excess ``x`` and the spread field
        ``hh`` (rounding is monotone too), so where tau is clearly positive at the smallest
        positive ``x`` and the smallest ``hh``, tau > 0 exactly where ``x > 0``; otherwise (no
        cover, full cover, zero optical depth, or a product near underflow) the grid's tau
        itself. The same value to the bit (the layer truth of the twin's sensors)."""
        lay = self.layer
        thr = self.threshold
        if np.isinf(thr) or not lay.optical_depth > 0:
            return float(np.mean(self._tau_at(time_s, None) > 0))
        g = self._gaussian_at(time_s, None)
        x = np.maximum(g - thr, 0.0) / lay.edge_width  # as _tau_at
        pos = x > 0
        if not pos.any():
            return float(np.mean(pos))
        t = lay.optical_depth * -np.expm1(-np.array([np.min(x, where=pos, initial=np.inf)],
                                                     x.dtype))
        if lay.optical_depth_spread > 0:
            # hh = -sin(phi) ha + cos(phi) hb >= -(max|ha| + max|hb|) at any time (a margin
            # for rounding): the factor's lower bound without the field; the field's own
            # minimum where that bound is too weak
            sp = lay.optical_depth_spread
            low = np.array([-self._spread_bound], np.float64)
            if not float((t * np.exp(sp * low - 0.5 * sp * sp)).astype(np.float32)[0]) > 1e-30:
                phi = 0.5 * np.pi * time_s / lay.evolution_timescale_s
                hh = -np.sin(phi) * self._ha + np.cos(phi) * self._hb
                low = np.array([np.min(hh, where=pos, initial=np.inf)], hh.dtype)
            t = t * np.exp(sp * low - 0.5 * sp * sp)
        if not float(t.astype(np.float32)[0]) > 1e-30:
            return float(np.mean(self._tau_at(time_s, None) > 0))
        return float(np.mean(pos))

    @cached_property
    def _spread_bound(self) -> float:
        """An upper bound of ``|hh|`` of :meth:`_tau_at` at any time: ``max|ha| + max|hb|``
        with a margin for the float64 rounding of the combination."""
        m = float(np.max(np.abs(self._ha))) + float(np.max(np.abs(self._hb)))
        return m * (1.0 + 1e-6) + 1e-6

    def _tau_at(self, time_s: float, nodes: np.ndarray | None) -> np.ndarray:
        """Optical depth on the whole grid (``nodes`` None, shape (n, n)) or at the flat grid
        indices ``nodes``; float32."""
        lay = self.layer
        thr = self.threshold
        shape = self._a.shape if nodes is None else np.shape(nodes)
        if np.isinf(thr) and thr > 0:
            return np.zeros(shape, dtype=self._a.dtype)
        if np.isinf(thr):
            return np.full(shape, lay.optical_depth, dtype=self._a.dtype)
        g = self._gaussian_at(time_s, nodes)
        x = np.maximum(g - thr, 0.0) / lay.edge_width
        tau = lay.optical_depth * -np.expm1(-x)
        if lay.optical_depth_spread > 0:
            # the orthogonal combination of A and B: independent of g, same spectrum
            phi = 0.5 * np.pi * time_s / lay.evolution_timescale_s
            ha, hb = (self._ha, self._hb) if nodes is None else (
                self._ha.ravel()[nodes], self._hb.ravel()[nodes])
            hh = -np.sin(phi) * ha + np.cos(phi) * hb
            s = lay.optical_depth_spread
            tau = tau * np.exp(s * hh - 0.5 * s * s)
        return tau.astype(np.float32)


class PointSnapshot:
    """A :class:`LayerSnapshot` computed lazily: :meth:`sample` of point positions evaluates
    the optical depth only at the grid nodes around them (bilinear, periodic, as
    :meth:`LayerSnapshot.sample`), so a station's record costs a few nodes instead of the
    whole grid; anything else (``tau``, ``cover_fraction``, footprint sampling) computes the
    full :class:`LayerSnapshot` once."""

    def __init__(self, layer_field: LayerField, time_s: float) -> None:
        self.field = layer_field
        self.layer = layer_field.layer
        self.time_s = float(time_s)
        u, v = self.layer.velocity_ms
        self.offset_m = (u * time_s, v * time_s)

    @cached_property
    def full(self) -> LayerSnapshot:
        return self.field.snapshot(self.time_s)

    @property
    def tau(self) -> np.ndarray:
        return self.full.tau

    @property
    def cover_fraction(self) -> float:
        if "full" in self.__dict__:  # the grid is there: its own share
            return self.full.cover_fraction
        return self.field.cover_fraction_at(self.time_s)

    @property
    def pyramid(self) -> list[np.ndarray]:
        return self.full.pyramid

    def sample(self, east_m: np.ndarray, north_m: np.ndarray, *,
               footprint_m: np.ndarray | None = None) -> np.ndarray:
        """Optical depth at ground-frame positions (bilinear, periodic) [1]; see
        :meth:`LayerSnapshot.sample` (with ``footprint_m`` it is that method)."""
        if footprint_m is not None:
            return self.full.sample(east_m, north_m, footprint_m=footprint_m)
        d = self.layer.grid_spacing_m
        e = np.asarray(east_m, dtype=np.float64)
        nn = np.asarray(north_m, dtype=np.float64)
        col = ((e - self.offset_m[0]) / d).ravel()
        row = ((nn - self.offset_m[1]) / d).ravel()
        ny, nx = self.field._a.shape
        r0, c0 = np.floor(row), np.floor(col)
        fr, fc = row - r0, col - c0
        r0 = r0.astype(np.int64) % ny
        c0 = c0.astype(np.int64) % nx
        r1, c1 = (r0 + 1) % ny, (c0 + 1) % nx
        corners = np.stack([r0 * nx + c0, r0 * nx + c1, r1 * nx + c0, r1 * nx + c1])
        t = self.field._tau_at(self.time_s, corners).astype(np.float64)
        out = ((1.0 - fr) * ((1.0 - fc) * t[0] + fc * t[1])
               + fr * ((1.0 - fc) * t[2] + fc * t[3]))
        return out.astype(np.float32).reshape(e.shape)
