"""Energy-versus-ramp Pareto fronts of PV allocations (seed appendix A, sections A.3.3 and A.4).

The decision variable is the allocation ``w`` of a fixed capacity over ``J`` candidate sites
(``sum w = 1``, ``w_j in [0, 1]``). The objectives are eq. A.2 (negative energy) and eq. A.3
(one or two percentiles of the aggregate ramp magnitude). Three searches are provided:

- :func:`nsga2_front`: NSGA-II (Deb et al. 2002, the genetic algorithm with tournament
  selection of the seed) through pymoo, with the whole population evaluated at once by
  :class:`skycast.siting.ramps.AggregateRamps`;
- :func:`grid_front`: exhaustive search over all weights on a regular simplex grid (1 % steps:
  176 851 allocations for four sites), the reference the genetic search is checked against;
- :func:`scenario_table`: the scenarios of the seed's tables A.3-A.4 (each single site, OPT at a
  chosen energy, EQ, MIN, user-named mixes).

References
----------
Deb K, Pratap A, Agarwal S, Meyarivan T (2002). A fast and elitist multiobjective genetic
algorithm: NSGA-II. IEEE Trans. Evol. Comput. 6(2), 182-197, doi:10.1109/4235.996017.
Blank J, Deb K (2020). pymoo: multi-objective optimization in Python. IEEE Access 8,
89497-89509, doi:10.1109/ACCESS.2020.2990567.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations
from math import comb

import numpy as np

from skycast.errors import BadInputError
from skycast.registry import Registry
from skycast.siting.ramps import AggregateRamps, normalise_weights

__all__ = [
    "SitingData",
    "Front",
    "nsga2_front",
    "grid_weights",
    "grid_front",
    "nondominated",
    "compare_fronts",
    "scenario_table",
    "pick_opt",
    "pick_min",
]


@dataclass
class SitingData:
    """Everything the objectives need, reduced from the power time series.

    Parameters
    ----------
    sites : list of str
        Candidate site ids (the order of every weight vector).
    site_energy_kwh : array (n_sites,)
        Energy of each site at full capacity over the record [kWh] (eq. A.2 with w = e_j).
    ramps : AggregateRamps
        Site ramp rates at full capacity [kW s-1] (eq. A.1), prepared for exact percentiles.
    """

    sites: list[str]
    site_energy_kwh: np.ndarray
    ramps: AggregateRamps

    def energy(self, w: np.ndarray) -> np.ndarray:
        """Aggregate energy [kWh] for weights (n_sites,) or (n_pop, n_sites)."""
        return np.asarray(w, float) @ self.site_energy_kwh

    def ramp(self, w: np.ndarray, q: float) -> np.ndarray:
        """Exact q-th percentile of the aggregate ramp magnitude [kW s-1] (eq. A.3)."""
        return self.ramps.percentile(w, q)


@dataclass
class Front:
    """A set of non-dominated allocations.

    Attributes
    ----------
    weights : array (n, n_sites)
    energy_kwh : array (n,)
    ramps_kw_per_s : array (n, n_q)
        One column per percentile in ``percentiles``.
    percentiles : tuple of float
    method : str
        ``nsga2`` or ``grid``.
    info : dict
        Search details (generations, evaluations, seed).
    """

    weights: np.ndarray
    energy_kwh: np.ndarray
    ramps_kw_per_s: np.ndarray
    percentiles: tuple[float, ...]
    method: str
    info: dict = field(default_factory=dict)

    def sorted(self) -> Front:
        """The front sorted by increasing energy."""
        o = np.lexsort((self.ramps_kw_per_s[:, 0], self.energy_kwh))
        return Front(self.weights[o], self.energy_kwh[o], self.ramps_kw_per_s[o],
                     self.percentiles, self.method, dict(self.info))

    @property
    def weight_std(self) -> np.ndarray:
        """Standard deviation of each member's weights (the colour swath of figure A.5)."""
        return np.std(self.weights, axis=1)


def nondominated(objectives: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of a minimisation problem.

    Parameters
    ----------
    objectives : array (n, m)

    Returns
    -------
    array of int
        Row indices of the Pareto set (duplicates of a point are kept once).
    """
    f = np.asarray(objectives, float)
    if f.shape[1] == 2:
        o = np.lexsort((f[:, 1], f[:, 0]))
        keep = []
        best = np.inf
        for i in o:
            if f[i, 1] < best:
                keep.append(i)
                best = f[i, 1]
        return np.array(keep, dtype=int)
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    idx = NonDominatedSorting().do(f, only_non_dominated_front=True)
    _, uniq = np.unique(np.round(f[idx], 12), axis=0, return_index=True)
    return np.sort(np.asarray(idx)[uniq])


def _objectives(data: SitingData, w: np.ndarray, percentiles, with_energy: bool) -> np.ndarray:
    cols = []
    if with_energy:
        cols.append(-data.energy(w))
    for q in percentiles:
        cols.append(data.ramp(w, q))
    return np.column_stack(cols)


def nsga2_front(
    data: SitingData,
    percentiles: tuple[float, ...] | list[float],
    *,
    with_energy: bool = True,
    population: int = 100,
    generations: int = 200,
    seed: int = 1,
    archive: bool = True,
    callback=None,
) -> Front:
    """Pareto front by NSGA-II over allocations on the simplex (section A.3.3).

    The genes are ``x in [0, 1]^J``; a repair operator divides by ``sum(x)`` so every evaluated
    individual satisfies the constraint of eq. A.3. The initial population holds the ``J``
    single-site allocations, the equal allocation and Dirichlet(1) draws. Every generation is
    evaluated in one vectorised call.

    Parameters
    ----------
    data : SitingData
    percentiles : sequence of float
        One percentile (the fronts of figure A.5) or two (the two-percentile runs of section A.4).
    with_energy : bool
        False minimises the ramp percentiles alone (the MIN scenario of table A.3).
    population, generations, seed : int
        NSGA-II population size, number of generations, random seed.
    archive : bool
        True returns the non-dominated set of every allocation evaluated during the run (an
        external archive, which keeps good members the last generation may have lost); False
        returns the non-dominated members of the final population only.
    callback : callable, optional
        Called with the generation number after each generation.

    Returns
    -------
    Front
        Non-dominated allocations, sorted by energy.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.callback import Callback
    from pymoo.core.problem import Problem
    from pymoo.core.repair import Repair
    from pymoo.optimize import minimize

    percentiles = tuple(float(q) for q in percentiles)
    if not percentiles:
        raise BadInputError("percentiles", "need at least one ramp percentile")
    n_obj = len(percentiles) + (1 if with_energy else 0)
    if n_obj < 2:
        raise BadInputError("percentiles", "without energy, give at least two percentiles")
    J = len(data.sites)
    counter = {"evaluations": 0}
    archive_x: list[np.ndarray] = []
    archive_f: list[np.ndarray] = []

    class _Problem(Problem):
        def __init__(self):
            super().__init__(n_var=J, n_obj=n_obj, xl=0.0, xu=1.0)

        def _evaluate(self, X, out, *args, **kwargs):
            w = normalise_weights(X)
            counter["evaluations"] += w.shape[0]
            F = _objectives(data, w, percentiles, with_energy)
            out["F"] = F
            if archive:
                # keep the running non-dominated set of everything evaluated
                ax = np.vstack(archive_x + [w])
                af = np.vstack(archive_f + [F])
                keep = nondominated(af)
                archive_x[:] = [ax[keep]]
                archive_f[:] = [af[keep]]

    class _Simplex(Repair):
        def _do(self, problem, X, **kwargs):
            return normalise_weights(X)

    class _CB(Callback):
        def notify(self, algorithm):
            if callback is not None:
                callback(algorithm.n_gen)

    rng = np.random.default_rng(seed)
    init = np.vstack([np.eye(J), np.full((1, J), 1.0 / J),
                      rng.dirichlet(np.ones(J), size=max(population - J - 1, 0))])[:population]
    algo = NSGA2(pop_size=population, sampling=init, repair=_Simplex(),
                 eliminate_duplicates=True)
    res = minimize(_Problem(), algo, ("n_gen", generations), seed=seed, verbose=False,
                   callback=_CB())
    if archive:
        X, F = archive_x[0], archive_f[0]
    else:
        X = normalise_weights(np.atleast_2d(res.X))
        F = np.atleast_2d(res.F)
    keep = nondominated(F)
    X, F = X[keep], F[keep]
    energy = -F[:, 0] if with_energy else data.energy(X)
    ramps = F[:, 1:] if with_energy else F
    return Front(X, energy, ramps, percentiles, "nsga2",
                 {"population": population, "generations": generations, "seed": seed,
                  "evaluations": counter["evaluations"], "with_energy": with_energy}).sorted()


def grid_weights(n_sites: int, *, steps: int = 100) -> np.ndarray:
    """All allocations with weights in multiples of ``1 / steps`` that sum to one.

    Parameters
    ----------
    n_sites : int
    steps : int
        100 gives 1 % steps.

    Returns
    -------
    array (comb(steps + n_sites - 1, n_sites - 1), n_sites)
    """
    if n_sites < 1 or steps < 1:
        raise BadInputError("grid", "n_sites and steps must be positive")
    n = comb(steps + n_sites - 1, n_sites - 1)
    out = np.empty((n, n_sites))
    # stars and bars: choose n_sites - 1 bar positions among steps + n_sites - 1 slots
    for row, bars in enumerate(combinations(range(steps + n_sites - 1), n_sites - 1)):
        prev = -1
        for j, b in enumerate(bars):
            out[row, j] = b - prev - 1
            prev = b
        out[row, -1] = steps + n_sites - 2 - prev
    return out / steps


def grid_front(
    data: SitingData, percentile: float, *, steps: int = 100, batch: int = 20000
) -> tuple[Front, np.ndarray, np.ndarray]:
    """Exhaustive search over the simplex grid: the reference for :func:`nsga2_front`.

    Parameters
    ----------
    data : SitingData
    percentile : float
    steps : int
        Grid resolution (100: 1 % steps).
    batch : int
        Allocations evaluated per vectorised call.

    Returns
    -------
    front : Front
        Non-dominated grid allocations (max energy, min ramp), sorted by energy.
    energy_kwh, ramp_kw_per_s : arrays (n_grid,)
        Objectives of every grid allocation.
    """
    W = grid_weights(len(data.sites), steps=steps)
    E = data.energy(W)
    R = np.concatenate([data.ramp(W[i:i + batch], percentile)
                        for i in range(0, W.shape[0], batch)])
    keep = nondominated(np.column_stack([-E, R]))
    f = Front(W[keep], E[keep], R[keep, None], (float(percentile),), "grid",
              {"steps": steps, "evaluations": int(W.shape[0])}).sorted()
    return f, E, R


FRONT_COMPARISONS: Registry = Registry("front-comparison", "front comparison")
"""The reference ramp at each energy by name (:func:`compare_fronts`):
``fn(energy_kwh, reference_sorted) -> ramp_ref``."""


@FRONT_COMPARISONS.register("attainment")
def _attainment(e: np.ndarray, ref: Front) -> np.ndarray:
    """The smallest ramp of any reference member with at least the energy (suffix minimum)."""
    suffix = np.minimum.accumulate(ref.ramps_kw_per_s[::-1, 0])[::-1]
    pos = np.searchsorted(ref.energy_kwh, e - 1e-9 * np.abs(e), side="left")
    return np.where(pos < ref.energy_kwh.size,
                    suffix[np.minimum(pos, ref.energy_kwh.size - 1)], np.nan)


@FRONT_COMPARISONS.register("interp")
def _interp(e: np.ndarray, ref: Front) -> np.ndarray:
    """Linear interpolation of the reference ramp between neighbouring members."""
    return np.interp(e, ref.energy_kwh, ref.ramps_kw_per_s[:, 0])


def compare_fronts(front: Front, reference: Front, *, method: str = "attainment") -> np.ndarray:
    """Relative ramp difference of each front member from a reference front at equal energy.

    Parameters
    ----------
    front, reference : Front
    method : {"attainment", "interp"}
        ``attainment``: the reference ramp at energy E is the smallest ramp of any reference
        member with energy >= E (what the reference achieves without losing energy), so a
        positive difference means the member is beaten by a reference allocation with at least
        its energy. ``interp``: linear interpolation between neighbouring reference members.

    Returns
    -------
    array (n_members,)
        ``(ramp - ramp_ref(E)) / ramp_ref(E)``; negative means the member is better. NaN where
        no reference member has at least the member's energy (attainment).
    """
    ref = reference.sorted()
    r = front.ramps_kw_per_s[:, 0]
    r_ref = FRONT_COMPARISONS.get(method)(front.energy_kwh, ref)
    return (r - r_ref) / r_ref


def pick_opt(front: Front, energy_kwh: float) -> int:
    """Index of the OPT allocation (table A.3) for a design energy.

    The member with the smallest (first) ramp percentile among those with at least the design
    energy; if no member reaches it, the member with the largest energy.
    """
    ok = np.flatnonzero(front.energy_kwh >= energy_kwh * (1 - 1e-12))
    if ok.size == 0:
        return int(np.argmax(front.energy_kwh))
    return int(ok[np.argmin(front.ramps_kw_per_s[ok, 0])])


def pick_min(front: Front, data: SitingData) -> int:
    """Index of the MIN allocation on a ramp-only front (table A.3).

    The member minimising the sum of its ramp percentiles, each divided by the equal
    allocation's value of that percentile (so both criteria weigh alike).
    """
    eq = np.full(len(data.sites), 1.0 / len(data.sites))
    scale = np.array([data.ramp(eq, q) for q in front.percentiles])
    score = (front.ramps_kw_per_s / np.where(scale > 0, scale, 1.0)).sum(axis=1)
    return int(np.argmin(score))


def scenario_table(
    data: SitingData,
    scenarios: dict[str, np.ndarray],
    percentiles: tuple[float, ...] | list[float],
) -> list[dict]:
    """Energy and ramp percentiles of named allocations (the seed's tables A.3 and A.4).

    Parameters
    ----------
    data : SitingData
    scenarios : dict name -> weights (n_sites,)
    percentiles : sequence of float

    Returns
    -------
    list of dict
        One row per scenario: ``scenario``, ``energy_kwh``, ``ramp_pNN_kw_per_s`` per
        percentile and ``w_<site>`` per site.
    """
    rows = []
    for name, w in scenarios.items():
        w = np.asarray(w, float)
        if w.shape != (len(data.sites),) or abs(w.sum() - 1) > 1e-6 or np.any(w < 0):
            raise BadInputError(f"scenario {name}", "weights must be non-negative, one per site, "
                                "summing to 1")
        row = {"scenario": name, "energy_kwh": float(data.energy(w))}
        for q in percentiles:
            row[f"ramp_p{q:g}_kw_per_s"] = float(data.ramp(w, q))
        for s, v in zip(data.sites, w, strict=True):
            row[f"w_{s}"] = float(v)
        rows.append(row)
    return rows
