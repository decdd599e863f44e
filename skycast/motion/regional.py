"""Regional motion: a layered, quality-controlled velocity field with a per-cell confidence.

A dense optical-flow field (:mod:`skycast.motion.flow`) gives a vector at every map cell, also
where nothing moves (clear sky, flat overcast, the static fill beyond the view) and where the
clouds change shape faster than they move. Advecting that raw field pushes its errors into the
forecast. :func:`regional_motion` keeps only what the vectors support:

1. **Forward-backward check** (Kalal et al. 2010): the flow from map 0 to map 1 and from map 1
   back to map 0; a cell is consistent when ``|d_f(x) + d_b(x + d_f(x))|`` is below
   ``fb_tol_cells`` and it is textured (:func:`skycast.motion.flow.textured_cells`).
2. **Layers with their own vectors**: the consistent cells' vectors are split into one or two
   layers in velocity space (:func:`skycast.motion.layers.resolve_layers`, which applies the
   level-1 removal steps 2a-2d of the seed's table 4.1 to each layer); a cell supports the layer
   whose vector it is within ``max(3 s, support_tol_cells)`` of (s the layer's robust spread).
3. **Regional field**: each layer's share near a cell is the Gaussian-weighted count of its
   supporting cells (``support_sigma_cells``); the cell's velocity is the share-weighted mix of
   the layer vectors (the dominant layer where no layer has support nearby).
4. **Confidence** ``c(x)`` in [0, 1]: the share of the textured cells near ``x`` whose vectors
   are consistent and support a layer (0 where nothing is textured nearby). Where clouds grow,
   decay or shear, the backward flow does not undo the forward one and the vectors scatter, so
   ``c`` falls there.

References
----------
Urquhart, B. (2014), section 4.3, table 4.1 (level 1 applied per layer).
Kalal, Z., Mikolajczyk, K., Matas, J. (2010). Forward-backward error: automatic detection of
tracking failures. ICPR 2010, 2756-2759. doi:10.1109/ICPR.2010.675
Peng, Z. et al. (2015). 3D cloud detection and tracking system for solar forecast using
multiple sky imagers. Solar Energy 118, 496-519. doi:10.1016/j.solener.2015.05.037
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycast.motion.layers import LayerMotion, resolve_layers
from skycast.motion.ncc import TileVectors

__all__ = ["RegionalMotion", "regional_motion", "forward_backward_error"]


@dataclass(frozen=True)
class RegionalMotion:
    """A pair's regional motion (module docstring).

    Attributes
    ----------
    velocity_ms : ndarray (2, rows, cols) float32, (u east, v north) [m s-1]
    confidence : ndarray (rows, cols) float32 in [0, 1]
    layers : list of LayerMotion (apparent velocities on the map [m s-1]), most vectors first
    spread_ms : robust spread of the supporting vectors about their layer [m s-1]
    n_textured, n_consistent, n_supporting : cell counts of steps 1-2
    """

    velocity_ms: np.ndarray
    confidence: np.ndarray
    layers: list[LayerMotion]
    spread_ms: float
    n_textured: int
    n_consistent: int
    n_supporting: int

    @property
    def u_ms(self) -> float:
        return self.layers[0].u_ms if self.layers else float("nan")

    @property
    def v_ms(self) -> float:
        return self.layers[0].v_ms if self.layers else float("nan")


def forward_backward_error(fwd_cells: np.ndarray, bwd_cells: np.ndarray) -> np.ndarray:
    """``|d_f(x) + d_b(x + d_f(x))|`` [cells] of two (2, rows, cols) displacement fields."""
    import cv2

    f = np.asarray(fwd_cells, np.float32)
    b = np.asarray(bwd_cells, np.float32)
    ny, nx = f.shape[1:]
    xx, yy = np.meshgrid(np.arange(nx, dtype=np.float32), np.arange(ny, dtype=np.float32))
    px, py = xx + f[0], yy + f[1]
    bx = cv2.remap(b[0], px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                   borderValue=np.nan)
    by = cv2.remap(b[1], px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                   borderValue=np.nan)
    return np.hypot(f[0] + bx, f[1] + by)


def _blur(a: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    return cv2.GaussianBlur(np.asarray(a, np.float32), (0, 0), float(sigma))


def regional_motion(map0, map1, dt_s: float, *, spacing_m: float, method: str = "dis",
                    fb_tol_cells: float = 1.0, support_tol_cells: float = 0.5,
                    support_sigma_cells: float = 12.0, max_layers: int = 2,
                    sample_step: int = 3, **method_options) -> RegionalMotion:
    """Layered, forward-backward checked velocity field of a map pair (module docstring).

    Parameters
    ----------
    map0, map1 : ndarray (rows, cols) float
        Cloud maps on one grid (NaN outside the view), ``map0`` the earlier.
    dt_s : float
        Time between them [s].
    spacing_m : float
        Grid spacing [m].
    method : str
        A dense motion method of :mod:`skycast.motion.interface` (``dis``, ``farneback``, ...);
        block matching (``ncc``) gives one uniform layer per NCC cluster, confidence 1 inside
        the view when level 1 kept vectors.
    fb_tol_cells : float
        Forward-backward error below which a cell's vector is consistent [cells per pair].
    support_tol_cells : float
        Floor of the distance to its layer vector within which a cell supports it [cells per
        pair] (else three robust spreads).
    support_sigma_cells : float
        Gaussian scale of a layer's region and of the confidence [cells].
    max_layers : int
        1 or 2.
    sample_step : int
        Consistent cells are sampled every ``sample_step`` rows and columns for the layer split.
    **method_options
        Passed to the motion method.

    Returns
    -------
    RegionalMotion
    """
    from skycast.motion.flow import textured_cells
    from skycast.motion.interface import get_method

    a = np.asarray(map0, np.float32)
    b = np.asarray(map1, np.float32)
    shape = a.shape
    valid = np.isfinite(a)
    fn = get_method(method)
    fwd = fn(a, b, dt_s, spacing_m=spacing_m, **method_options)
    to_cells = float(dt_s) / float(spacing_m)
    if fwd.field_ms is None:  # block matching: uniform layers from the NCC clusters
        layers = resolve_layers(fwd.vectors, max_layers=max_layers) if fwd.vectors else []
        vel = np.zeros((2, *shape), np.float32)
        conf = np.zeros(shape, np.float32)
        if layers:
            vel[0], vel[1] = layers[0].u_ms, layers[0].v_ms
            conf[valid] = 1.0
        n = int(fwd.n_vectors)
        return RegionalMotion(vel, conf, layers, 0.0, n, n, n)
    bwd = fn(b, a, dt_s, spacing_m=spacing_m, **method_options)
    df = fwd.field_ms * np.float32(to_cells)
    db = bwd.field_ms * np.float32(to_cells)
    fb = forward_backward_error(df, db)
    tex = textured_cells(a) & textured_cells(b)
    with np.errstate(invalid="ignore"):
        cons = tex & (fb < fb_tol_cells)
    sub = np.zeros(shape, bool)
    sub[::sample_step, ::sample_step] = True
    rr, cc = np.nonzero(cons & sub)
    layers: list[LayerMotion] = []
    if rr.size >= 8:
        u = fwd.field_ms[0][rr, cc].astype(float)
        v = fwd.field_ms[1][rr, cc].astype(float)
        z = np.zeros(rr.size)
        tv = TileVectors(rr.astype(float), cc.astype(float), v * 0, u * 0, u, v, z + 1.0,
                         np.zeros(rr.size, np.uint8), int(tex.sum()), float(dt_s),
                         float(spacing_m))
        layers = resolve_layers(tv, max_layers=max_layers, min_corr=0.0)
    n_tex, n_cons = int(tex.sum()), int(cons.sum())
    if not layers:
        return RegionalMotion(np.zeros((2, *shape), np.float32), np.zeros(shape, np.float32),
                              [], float("nan"), n_tex, n_cons, 0)
    vecs = np.array([[lay.u_ms, lay.v_ms] for lay in layers])  # (k, 2) m/s
    du = fwd.field_ms[0][None] - vecs[:, 0, None, None].astype(np.float32)
    dv = fwd.field_ms[1][None] - vecs[:, 1, None, None].astype(np.float32)
    dist = np.hypot(du, dv) * np.float32(to_cells)  # (k, rows, cols) cells per pair
    nearest = np.argmin(dist, axis=0)
    dmin = np.take_along_axis(dist, nearest[None], 0)[0]
    spreads = []
    support = np.zeros((len(layers), *shape), bool)
    for k in range(len(layers)):
        mine = cons & (nearest == k)
        d = dmin[mine]
        s = float(1.4826 * np.median(d)) if d.size else 0.0
        support[k] = mine & (dmin <= max(3.0 * s, support_tol_cells))
        spreads.append((s, int(support[k].sum())))
    share = np.stack([_blur(support[k], support_sigma_cells) for k in range(len(layers))])
    tot = share.sum(axis=0)
    vel = np.zeros((2, *shape), np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(len(layers)):
            wk = np.where(tot > 1e-4, share[k] / np.maximum(tot, 1e-12), 1.0 if k == 0 else 0.0)
            vel[0] += wk * np.float32(vecs[k, 0])
            vel[1] += wk * np.float32(vecs[k, 1])
        tex_b = _blur(tex, support_sigma_cells)
        conf = np.where(tex_b > 1e-3, _blur(support.any(axis=0), support_sigma_cells)
                        / np.maximum(tex_b, 1e-12), 0.0)
    conf = np.clip(conf, 0.0, 1.0).astype(np.float32)
    conf[~valid] = 0.0
    n_sup = int(sum(n for _, n in spreads))
    spread_cells = (float(np.sqrt(sum(s * s * n for s, n in spreads) / max(n_sup, 1)))
                    if n_sup else 0.0)
    return RegionalMotion(vel, conf, layers, spread_cells / to_cells, n_tex, n_cons, n_sup)
