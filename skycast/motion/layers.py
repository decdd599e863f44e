"""Two cloud layers moving differently: splitting a pair's motion vectors into layers.

A single-camera cloud map is built at one assumed height H. A layer at height H' moving at
(u', v') appears on it to move at ``(H / H') (u', v')`` (eq. 6.1 scales positions by H / H'),
so two layers with different heights or winds give two clusters of vectors in velocity space.
:func:`resolve_layers` finds them: a two-centre k-means (Lloyd iterations on the east and north
components with cluster medians, started from the median and the farthest vector that has
neighbours, so an isolated wrong match cannot seed a cluster), accepted when both
clusters hold enough vectors and their centres are further apart than twice the pooled
robust spread inside the clusters (and at least ``min_separation_ms``); each cluster then gets
the level-1 removal steps of table 4.1 (:func:`skycast.motion.qc.level1`). Otherwise the pair
has one layer.

Which cluster belongs to which height cannot be told from one camera's apparent motion alone;
:func:`rescale` converts an apparent velocity when the layer's height is known (stereo,
ceilometer, a configured height).

References
----------
Urquhart, B. (2014), section 4.3 (vectors), eq. 6.1 (the height scaling of the map).
Peng, Z., Yu, D., Huang, D., Heiser, J., Yoo, S., Kalb, P. (2015). 3D cloud detection and
tracking system for solar forecast using multiple sky imagers. Solar Energy 118, 496-519.
doi:10.1016/j.solener.2015.05.037
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycast.motion.ncc import FLAG_SEARCH_EDGE, TileVectors
from skycast.motion.qc import MIN_CORRELATION, level1

__all__ = ["LayerMotion", "resolve_layers", "rescale", "LAYER_VECTOR_STEP_PX"]

LAYER_VECTOR_STEP_PX = 12
"""Tile step [cells] of the NCC vectors (16-cell tiles, :func:`skycast.motion.ncc.ncc_vectors`)
that the layers are split from when the motion method is a dense one and gives no vectors of
its own (the nightly default, ``dis``): tiles overlapping by a quarter, 46 % of the tiles (and
of the correlation cost) of the half-overlapping ``ncc`` method's (step 8). Side-by-side tiles
(16) cost 27 % but lowered the demo day's image forecast by up to 0.02 in skill and correlation
(fewer issues steered by the cumulus layer); measured in docs/MOTION.md ("Layer vectors")."""


@dataclass(frozen=True)
class LayerMotion:
    """One layer's motion in a pair: apparent (u, v) on the map [m s-1] and its vectors."""

    u_ms: float
    v_ms: float
    n_vectors: int
    fraction: float
    member: np.ndarray  # bool (n,) over the input vectors


def rescale(u_ms, v_ms, *, map_height_m: float, layer_height_m: float):
    """Velocity of a layer at ``layer_height_m`` from its apparent velocity on a map built at
    ``map_height_m``: ``(H' / H) (u, v)`` [m s-1]."""
    f = float(layer_height_m) / float(map_height_m)
    return np.asarray(u_ms, float) * f, np.asarray(v_ms, float) * f


def _kmeans2(x: np.ndarray, n_iter: int = 30) -> np.ndarray:
    med = np.median(x, axis=0)
    d = np.hypot(*(x - med).T)
    # the second centre starts at the farthest vector that has neighbours (a cluster, not an
    # isolated wrong match): at least 5 % of the vectors within the bulk's robust spread
    sub = x if len(x) <= 1000 else x[:: int(np.ceil(len(x) / 1000))]
    radius = max(_spread(x), 0.3)
    nb = _neighbours(x, sub, radius) * (len(x) / len(sub))
    d[nb < max(3.0, 0.05 * len(x))] = -1.0
    far = x[int(np.argmax(d))]
    c = np.stack([med, far])
    lab = np.zeros(len(x), dtype=int)
    for _ in range(n_iter):
        d = np.hypot(x[:, None, 0] - c[None, :, 0], x[:, None, 1] - c[None, :, 1])
        new = np.argmin(d, axis=1)
        if np.array_equal(new, lab) and _ > 0:
            break
        lab = new
        for k in range(2):
            if (lab == k).any():
                c[k] = np.median(x[lab == k], axis=0)
    return lab


def _neighbours(x: np.ndarray, sub: np.ndarray, radius: float) -> np.ndarray:
    """For each row of ``x``, how many rows of ``sub`` lie closer than ``radius``
    (``hypot`` of the component differences ``< radius``).

    Counted by a k-d tree (:class:`scipy.spatial.cKDTree`) within radii just inside and just
    outside ``radius``; a row whose two counts differ (a point within rounding of the radius)
    is counted by ``hypot`` itself, so the counts are those of the direct comparison."""
    from scipy.spatial import cKDTree

    tree = cKDTree(sub)
    lo = tree.query_ball_point(x, radius * (1 - 1e-9), return_length=True)
    hi = tree.query_ball_point(x, radius * (1 + 1e-9), return_length=True)
    out = np.asarray(lo, dtype=np.int64)
    for i in np.flatnonzero(np.asarray(hi) != out):
        out[i] = int((np.hypot(x[i, 0] - sub[:, 0], x[i, 1] - sub[:, 1]) < radius).sum())
    return out


def _spread(x: np.ndarray) -> float:
    """Robust spread: 1.4826 x median absolute distance to the median (per component, RMS)."""
    if len(x) < 2:
        return 0.0
    mad = 1.4826 * np.median(np.abs(x - np.median(x, axis=0)), axis=0)
    return float(np.sqrt(np.mean(mad**2)))


def resolve_layers(vectors: TileVectors, *, max_layers: int = 2, min_corr: float = MIN_CORRELATION,
                   min_separation_ms: float = 1.0, min_fraction: float = 0.1,
                   min_vectors: int = 4, separation_sigmas: float = 2.0) -> list[LayerMotion]:
    """Split a pair's NCC vectors into one or two layers (module docstring).

    Parameters
    ----------
    vectors : TileVectors
        Raw vectors of the pair (:func:`skycast.motion.ncc.ncc_vectors`).
    max_layers : int
        1 or 2.
    min_corr : float
        Vectors must correlate above this (table 4.1, 1).
    min_separation_ms : float
        Smallest distance of two cluster centres [m s-1] to call them two layers.
    min_fraction, min_vectors : float, int
        Smallest share and number of the candidate vectors each layer must hold.

    Returns
    -------
    list of LayerMotion
        Layers ordered by their number of vectors (most first); empty when no vector passes.
    """
    ok = (vectors.corr > min_corr) & ((vectors.flags & FLAG_SEARCH_EDGE) == 0)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return []
    x = np.stack([vectors.u_ms[idx], vectors.v_ms[idx]], axis=1)
    groups = [np.ones(idx.size, bool)]
    if max_layers >= 2 and idx.size >= 2 * min_vectors:
        lab = _kmeans2(x)
        n0, n1 = int((lab == 0).sum()), int((lab == 1).sum())
        need = max(min_vectors, min_fraction * idx.size)
        if min(n0, n1) >= need:
            c0, c1 = np.median(x[lab == 0], axis=0), np.median(x[lab == 1], axis=0)
            pooled = np.sqrt((_spread(x[lab == 0]) ** 2 * n0 + _spread(x[lab == 1]) ** 2 * n1)
                             / (n0 + n1))
            sep = float(np.hypot(*(c0 - c1)))
            if sep > max(min_separation_ms, separation_sigmas * pooled):
                groups = [lab == 0, lab == 1]
    out = []
    for g in groups:
        member = np.zeros(len(vectors), bool)
        member[idx[g]] = True
        l1 = level1(vectors.select(member), min_corr=min_corr)
        if l1.n_kept == 0:
            continue
        kept = np.zeros(len(vectors), bool)
        kept[np.flatnonzero(member)[l1.kept]] = True
        out.append(LayerMotion(l1.u_ms, l1.v_ms, l1.n_kept, float(g.mean()), kept))
    out.sort(key=lambda lay: -lay.n_vectors)
    return out
