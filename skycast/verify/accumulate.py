"""Verification accumulators: ``init``, ``accumulate``, ``merge``, ``second_pass``, ``finish``.

The pySTEPS pattern (``det_cont_fct_init / _accum / _merge / _compute``) over (forecast,
observed, reference) samples grouped by forecast horizon and, optionally, sky condition. A
month is verified chunk by chunk (on Dask or in a loop): each chunk's state is built by
:func:`accumulate`, states are combined by :func:`merge` in any order and grouping, and
:func:`finish` computes the metrics of :mod:`skycast.verify.metrics`:

>>> st = init(("errors", "pearson"))
>>> for chunk in chunks:                                       # doctest: +SKIP
...     accumulate(st, horizon_s=chunk.h, forecast=chunk.f, observed=chunk.o,
...                reference=chunk.r)
>>> result = finish(st)                                        # doctest: +SKIP

Moment-based metrics (MBE, MAE, RMSE and their normalised forms, Pearson, the 1:1 dispersion,
the RMSD about the P5-P95 line) come from merged co-moments, equal to one pass over all data to
rounding. Rank and percentile metrics (Spearman, the P5-P95 line) are exact: the first pass
keeps exact value tables (:class:`skycast.verify.moments.ValueTable`); :func:`second_pass`
freezes the merged tables into rank look-ups and reference lines, and a second pass over the
same chunks (:func:`accumulate_second`, merged by adding) supplies the rank products and the
mean absolute distance about the line. Nothing is binned or sampled.

The state is plain Python and numpy (picklable), so it travels between Dask workers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import xarray as xr

from skycast.errors import BadInputError
from skycast.verify._chunks import ALL, CONDITIONS, Chunk, Layout, broadcast, layout, prepare
from skycast.verify._sorting import CodeTable, ranks_in
from skycast.verify.interface import DEFAULT_METRICS, get_method
from skycast.verify.metrics import AEF, AER, EF, ER, F, O, R, p5p95_line
from skycast.verify.moments import Moments, ValueTable

__all__ = ["VerifySpec", "VerifyState", "KeyState", "SecondPass", "init", "accumulate", "merge",
           "needs_second_pass", "second_pass", "accumulate_second", "merge_second_sums",
           "finish", "verify_arrays", "ALL", "CONDITIONS"]

_SECOND_KEYS = ("rank_fo", "rank_ro", "abs_line")


@dataclass(frozen=True)
class VerifySpec:
    """What is verified and how (fixed at :func:`init`; merged states must share it).

    Attributes
    ----------
    metrics : tuple of str
        Registered metric group names (:mod:`skycast.verify.interface`).
    reference : bool
        Whether samples carry a reference forecast (reference metrics, skill).
    by_sky_condition : bool
        Split every metric by sky condition (needs ``cloud_fraction`` or ``sky_condition``).
    max_zenith_deg : float
        Samples with ``zenith_deg`` at or above this are left out (section 6.5.2.1: 80 deg).
    cloudy_kt : float
        Cloudy threshold of the contingency (table 6.2: kt <= 0.7 is cloudy).
    cloud_fraction_range : tuple of float
        Cloud fractions admitted to the contingency (table 6.2: 0.2 <= cf <= 0.8).
    units : str
        Units of forecast, observed and reference (``W m-2``, ``W``, ``1``), for the result.
    """

    metrics: tuple[str, ...] = DEFAULT_METRICS
    reference: bool = True
    by_sky_condition: bool = False
    max_zenith_deg: float = 80.0
    cloudy_kt: float = 0.7
    cloud_fraction_range: tuple[float, float] = (0.2, 0.8)
    units: str = "W m-2"

    @property
    def blocks(self) -> frozenset:
        out: set[str] = set()
        for m in self.metrics:
            out |= get_method(m).blocks
        return frozenset(out)


@dataclass
class KeyState:
    """Merged state of one sample group (one horizon, one sky condition)."""

    n_missing: int = 0
    n_zenith_excluded: int = 0
    core: Moments | None = None
    tables: dict[str, ValueTable] = field(default_factory=dict)
    contingency: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype="int64"))

    def merge(self, other: KeyState) -> KeyState:
        core = (other.core if self.core is None else
                self.core if other.core is None else self.core.merge(other.core))
        tables = dict(self.tables)
        for k, t in other.tables.items():
            tables[k] = tables[k].merge(t) if k in tables else t
        return KeyState(self.n_missing + other.n_missing,
                        self.n_zenith_excluded + other.n_zenith_excluded, core, tables,
                        self.contingency + other.contingency)


@dataclass
class VerifyState:
    """The accumulator: a spec and one :class:`KeyState` per ``(horizon_s, condition)``."""

    spec: VerifySpec
    keys: dict[tuple[int, str], KeyState] = field(default_factory=dict)

    @property
    def horizons_s(self) -> list[int]:
        return sorted({h for h, _ in self.keys})


def init(metrics: tuple[str, ...] | list[str] | None = None, *, reference: bool = True,
         by_sky_condition: bool = False, max_zenith_deg: float = 80.0,
         cloudy_kt: float = 0.7, cloud_fraction_range: tuple[float, float] = (0.2, 0.8),
         units: str = "W m-2") -> VerifyState:
    """An empty accumulator (see :class:`VerifySpec` for the arguments).

    Raises
    ------
    skycast.registry.UnknownMethodError
        An unknown metric group name (the message lists the valid ones).
    """
    names = tuple(DEFAULT_METRICS if metrics is None else metrics)
    for m in names:
        get_method(m)
    lo, hi = cloud_fraction_range
    spec = VerifySpec(names, bool(reference), bool(by_sky_condition), float(max_zenith_deg),
                      float(cloudy_kt), (float(lo), float(hi)), units)
    return VerifyState(spec)


# -- first pass --------------------------------------------------------------------------------


def accumulate(state: VerifyState, *, horizon_s, forecast, observed, reference=None,
               zenith_deg=None, cloud_fraction=None, sky_condition=None, forecast_kt=None,
               observed_kt=None) -> VerifyState:
    """Add one chunk of samples to ``state`` (in place; returns it).

    Parameters
    ----------
    state : VerifyState
        From :func:`init` (or a previous :func:`accumulate` / :func:`merge`).
    horizon_s : array_like, shape (n,) or broadcastable
        Forecast horizon of each sample [s, whole seconds] (or ``timedelta64``).
    forecast, observed, reference : array_like, shape (n,)
        Forecast, measurement and reference forecast (``spec.units``); NaN is missing.
        Value tables keep the input dtype (float32 data stay float32, exactly).
    zenith_deg : array_like, optional
        Solar zenith at the valid time [deg] (daylight filter, section 6.5.2.1).
    cloud_fraction : array_like, optional
        Cloud fraction [-] at issue time (sky condition; contingency filter of table 6.2).
    sky_condition : array_like of int, optional
        Sky condition codes (:mod:`skycast.verify.sky`), instead of ``cloud_fraction``.
    forecast_kt, observed_kt : array_like, optional
        Clear-sky indices [-] for the contingency of table 6.2.

    Raises
    ------
    BadInputError
        Columns that do not broadcast, horizons that are not whole seconds, a missing reference
        or sky condition the spec asks for, missing contingency columns, cloud fractions
        outside 0..1.
    """
    spec = state.spec
    ch = prepare(spec, horizon_s, forecast, observed, reference, zenith_deg, cloud_fraction,
                 sky_condition, forecast_kt, observed_kt)
    lay = layout(ch)
    if ch.core_ok.all():
        n_missing = n_zen = np.zeros(len(lay.keys), "int64")
    else:
        n_missing = lay.per_group((ch.zen_ok | ch.zen_nan) & ~ch.core_ok)
        n_zen = lay.per_group(~ch.zen_ok & ~ch.zen_nan)
    partial = [KeyState(int(a), int(b)) for a, b in zip(n_missing, n_zen, strict=True)]
    blocks = spec.blocks
    if "core" in blocks:
        _core_block(spec, ch, lay, partial)
    if "contingency" in blocks:
        _contingency_block(spec, ch, lay, partial)
    for key, ks in zip(lay.keys, partial, strict=True):
        state.keys[key] = state.keys[key].merge(ks) if key in state.keys else ks
    return state


def _core_block(spec: VerifySpec, ch: Chunk, lay: Layout, partial: list[KeyState]) -> None:
    names = [k for k in ("forecast", "observed", "reference") if k in ch.cols]
    tables = "tables" in spec.blocks
    k = 7 if spec.reference else 4
    for ks, (_, sel) in zip(partial, lay.selectors(), strict=True):
        raw = {name: ch.cols[name][sel] for name in names}
        n = raw["forecast"].size
        if n == 0:
            continue
        x = np.empty((k, n))
        x[F] = raw["forecast"]
        x[O] = raw["observed"]
        np.subtract(x[F], x[O], out=x[EF])
        np.abs(x[EF], out=x[AEF])
        if spec.reference:
            x[R] = raw["reference"]
            np.subtract(x[R], x[O], out=x[ER])
            np.abs(x[ER], out=x[AER])
        ks.core = Moments.of_rows(x)
        if tables:
            ks.tables = {name: ValueTable.of(v) for name, v in raw.items()}


def _contingency_block(spec: VerifySpec, ch: Chunk, lay: Layout,
                       partial: list[KeyState]) -> None:
    need = [c for c in ("forecast_kt", "observed_kt", "cloud_fraction") if c not in ch.cols]
    if need:
        raise BadInputError(", ".join(need), "the contingency of table 6.2 needs forecast_kt, "
                                             "observed_kt and cloud_fraction")
    fk = np.asarray(ch.cols["forecast_kt"], dtype="float64")
    ok = np.asarray(ch.cols["observed_kt"], dtype="float64")
    cf = np.asarray(ch.cols["cloud_fraction"], dtype="float64")
    lo, hi = spec.cloud_fraction_range
    use = (np.isfinite(fk) & np.isfinite(ok) & np.isfinite(cf) & (cf >= lo) & (cf <= hi)
           & ch.zen_ok)
    cell = (ok <= spec.cloudy_kt).astype("int64") * 2 + (fk <= spec.cloudy_kt)
    counts = np.stack([lay.per_group(use & (cell == i)) for i in range(4)], axis=1)
    for ks, row in zip(partial, counts, strict=True):
        ks.contingency = row.astype("int64")


def merge(a: VerifyState, b: VerifyState) -> VerifyState:
    """The state of the union of both states' samples (a new object; inputs are unchanged).

    Raises
    ------
    ValueError
        States made with different specs.
    """
    if a.spec != b.spec:
        raise ValueError(f"cannot merge states of different specs: {a.spec} and {b.spec}")
    keys = dict(a.keys)
    for k, ks in b.keys.items():
        keys[k] = keys[k].merge(ks) if k in keys else ks
    return VerifyState(a.spec, keys)


def _with_all(state: VerifyState) -> dict[tuple[int, str], KeyState]:
    """Keys including the ``all`` condition of every horizon (the merge over conditions)."""
    if not state.spec.by_sky_condition:
        return dict(state.keys)
    out = dict(state.keys)
    for h in state.horizons_s:
        parts = [ks for (hh, c), ks in state.keys.items() if hh == h]
        tot = KeyState()
        for ks in parts:
            tot = tot.merge(ks)
        out[(h, ALL)] = tot
    return out


# -- second pass -------------------------------------------------------------------------------


def needs_second_pass(state: VerifyState) -> bool:
    """Whether any selected metric group needs :func:`second_pass`."""
    return any(get_method(m).second_pass for m in state.spec.metrics)


@dataclass
class SecondPass:
    """Frozen look-ups from the merged first pass, and the second pass's sums.

    ``lookup[key][name]`` is the centred ranks of the merged value table of ``name``
    (``forecast``, ``observed``, ``reference``) in group ``key``; ``lines[key]`` the
    ``(a, b, c)`` of the P5-P95 line; ``sums[key]`` holds ``rank_fo``, ``rank_ro`` (sums of
    products of centred ranks) and ``abs_line`` (sum of ``|a f + b o + c|``).
    """

    spec: VerifySpec
    lookup: dict[tuple[int, str], dict[str, CodeTable]]
    lines: dict[tuple[int, str], tuple[float, float, float]]
    sums: dict[tuple[int, str], dict[str, float]]

    def empty(self) -> SecondPass:
        """The same look-ups with zero sums (what each chunk's second pass starts from)."""
        return replace(self, sums={k: dict.fromkeys(_SECOND_KEYS, 0.0) for k in self.sums})


def second_pass(state: VerifyState) -> SecondPass:
    """Freeze a merged first-pass state into the look-ups of the second pass (zero sums)."""
    keys = _with_all(state)
    lookup, lines = {}, {}
    want_p5 = "dispersion_p5p95" in state.spec.metrics
    for k, ks in keys.items():
        if not ks.tables:
            continue
        lk = {}
        for name, tab in ks.tables.items():
            m = (tab.n + 1) / 2.0
            lk[name] = CodeTable(tab.values, tab.ranks() - m)
        lookup[k] = lk
        if want_p5 and ks.tables["observed"].n:
            a, b, c, _, _ = p5p95_line(ks.tables["observed"])
            lines[k] = (a, b, c)
    sums = {k: dict.fromkeys(_SECOND_KEYS, 0.0) for k in keys}
    return SecondPass(state.spec, lookup, lines, sums)


def accumulate_second(sp: SecondPass, *, horizon_s, forecast, observed, reference=None,
                      zenith_deg=None, cloud_fraction=None, sky_condition=None,
                      forecast_kt=None, observed_kt=None) -> SecondPass:
    """Add one chunk's second-pass sums to ``sp`` (in place; returns it).

    The chunk must be one of those the first pass saw (same columns); samples whose values
    the merged tables do not hold raise an error instead of being ranked wrongly.
    """
    spec = sp.spec
    ch = prepare(spec, horizon_s, forecast, observed, reference, zenith_deg, cloud_fraction,
                 sky_condition, forecast_kt, observed_kt)
    lay = layout(ch)
    names = [k for k in ("forecast", "observed", "reference") if k in ch.cols]
    for key, sel in lay.selectors():
        tks = [key] + ([(key[0], ALL)] if spec.by_sky_condition else [])
        for tk in tks:
            if tk not in sp.sums:
                raise BadInputError(f"horizon {tk[0]} s / {tk[1]}", "the second pass saw a "
                                    "group the first pass did not")
        raw = {name: ch.cols[name][sel] for name in names}
        if raw["forecast"].size == 0:
            continue
        where = f"horizon {key[0]} s / {key[1]}"
        lks = [sp.lookup.get(tk) for tk in tks]
        if lks[0] is not None:
            ranks = {name: ranks_in(raw[name], [lk[name] for lk in lks], where)
                     for name in lks[0]}
            for i, tk in enumerate(tks):
                sums = sp.sums[tk]
                # einsum, not np.dot: a threaded BLAS dot spins on busy machines
                sums["rank_fo"] += float(np.einsum("i,i->", ranks["forecast"][i],
                                                   ranks["observed"][i]))
                if "reference" in ranks:
                    sums["rank_ro"] += float(np.einsum("i,i->", ranks["reference"][i],
                                                       ranks["observed"][i]))
        for tk in tks:
            line = sp.lines.get(tk)
            if line is not None:
                la, lb, lc = line
                fo = raw["forecast"].astype("float64")
                oo = raw["observed"].astype("float64")
                sp.sums[tk]["abs_line"] += float(np.abs(la * fo + lb * oo + lc).sum())
    return sp


def merge_second_sums(a: dict, b: dict) -> dict:
    """Add two second-pass ``sums`` mappings (the merge of the second pass)."""
    out = {k: dict(v) for k, v in a.items()}
    for k, v in b.items():
        if k not in out:
            out[k] = dict(v)
        else:
            for name, x in v.items():
                out[k][name] += x
    return out


# -- finish ------------------------------------------------------------------------------------


def finish(state: VerifyState, second: SecondPass | None = None) -> xr.Dataset:
    """The metrics of every group, as a Dataset with dims ``(horizon, sky_condition)``.

    Parameters
    ----------
    state : VerifyState
        The merged first pass.
    second : SecondPass, optional
        The merged second pass (required when :func:`needs_second_pass`).

    Returns
    -------
    xarray.Dataset
        Coordinates ``horizon`` (timedelta64[ns]), ``horizon_s`` (int, along horizon) and
        ``sky_condition`` (``all`` or ``all, clear, partly_cloudy, overcast, unclassified``);
        variables ``n`` (samples used), ``n_missing``, ``n_zenith_excluded`` and the metrics of
        the selected groups (float64, NaN where undefined; units in attributes).

    Raises
    ------
    ValueError
        A second-pass metric without ``second``.
    """
    spec = state.spec
    if needs_second_pass(state) and second is None:
        raise ValueError(f"metrics {spec.metrics} need the second pass: call second_pass() "
                         "and accumulate_second() over the same chunks")
    keys = _with_all(state)
    hs = state.horizons_s
    conds = list(CONDITIONS) if spec.by_sky_condition else [ALL]
    groups = [get_method(m) for m in spec.metrics]
    names = ["n", "n_missing", "n_zenith_excluded"] + [o for g in groups for o in g.outputs]
    data = {k: np.full((len(hs), len(conds)), np.nan) for k in names}
    zero = dict.fromkeys(_SECOND_KEYS, 0.0)
    for i, h in enumerate(hs):
        for j, c in enumerate(conds):
            ks = keys.get((h, c))
            if ks is None:
                ks = KeyState()
            data["n"][i, j] = ks.core.n if ks.core is not None else 0
            data["n_missing"][i, j] = ks.n_missing
            data["n_zenith_excluded"][i, j] = ks.n_zenith_excluded
            ss = second.sums.get((h, c), zero) if second is not None else zero
            for g in groups:
                for name, v in g.finish(ks, ss, spec).items():
                    data[name][i, j] = v
    ds = xr.Dataset(
        {k: (("horizon", "sky_condition"), v) for k, v in data.items()},
        coords={"horizon": ("horizon", np.asarray(hs, "int64").astype("timedelta64[s]")
                            .astype("timedelta64[ns]")),
                "horizon_s": ("horizon", np.asarray(hs, "int64")),
                "sky_condition": ("sky_condition", np.asarray(conds, dtype=object))})
    for k in ds.data_vars:
        ds[k].attrs["units"] = _units(k, spec.units)
    ds.attrs.update({"metrics": list(spec.metrics), "max_zenith_deg": spec.max_zenith_deg,
                     "reference": int(spec.reference)})
    return ds


def _units(name: str, units: str) -> str:
    base = name.removeprefix("reference_")
    if base in ("mbe", "mae", "rmse", "mean_observed", "mad_1to1", "rmsd_1to1"):
        return units
    if base in ("p5", "p95", "mad_p5p95", "rmsd_p5p95"):
        return f"{units} (observed)"
    return "1"


def verify_arrays(*, horizon_s, forecast, observed, reference=None, metrics=None,
                  n_chunks: int = 1, **kw: Any) -> xr.Dataset:
    """Both passes over in-memory samples (split into ``n_chunks`` to bound memory).

    ``kw``: the optional sample columns of :func:`accumulate` and the keyword arguments of
    :func:`init`. Returns :func:`finish`'s Dataset.
    """
    col_names = ("zenith_deg", "cloud_fraction", "sky_condition", "forecast_kt", "observed_kt")
    cols = {k: kw.pop(k) for k in col_names if k in kw}
    st = init(metrics, reference=reference is not None, **kw)
    base = {"horizon_s": horizon_s, "forecast": forecast, "observed": observed,
            "reference": reference, **cols}
    given = {k: v for k, v in base.items() if v is not None}
    arrs = broadcast(given)
    n = arrs["forecast"].size
    bounds = np.linspace(0, n, max(1, int(n_chunks)) + 1).astype("int64")
    chunks = [{k: v.ravel()[a:b] for k, v in arrs.items()} for a, b in
              zip(bounds[:-1], bounds[1:], strict=True)]
    for c in chunks:
        accumulate(st, **c)
    sp = None
    if needs_second_pass(st):
        sp = second_pass(st)
        for c in chunks:
            accumulate_second(sp, **c)
    return finish(st, sp)


def records(result: xr.Dataset, condition: str = ALL) -> list[dict[str, Any]]:
    """One ``{horizon_s, n, n_missing, n_zenith_excluded, metric: value}`` mapping per horizon
    of one sky condition (counts as int, metrics as float, NaN kept)."""
    sub = result.sel(sky_condition=condition)
    counts = ("n", "n_missing", "n_zenith_excluded")
    out = []
    for i, h in enumerate(sub["horizon_s"].values):
        row: dict[str, Any] = {"horizon_s": int(h)}
        for k in sub.data_vars:
            v = float(sub[k].values[i])
            row[k] = int(v) if k in counts else v
        out.append(row)
    return out
