"""Metric groups: what each verification metric is, computed from merged exact state.

Each :class:`MetricGroup` names the state blocks it needs (filled by
:mod:`skycast.verify.accumulate`) and turns one group's merged state (one horizon, one sky
condition) into its metrics. ``f`` is the forecast, ``o`` the observation, ``r`` the reference
forecast (persistence), ``n`` the number of samples, ``<o>`` the mean observation.

==================  =====================================================================
group               metrics
==================  =====================================================================
errors              ``mbe = mean(f - o)``, ``mae = mean(|f - o|)``,
                    ``rmse = sqrt(mean((f - o)**2))`` (Solar Forecast Arbiter definitions),
                    ``nmbe, nmae, nrmse`` = the same divided by ``<o>`` (seed section
                    6.5.2.1: normalised by the mean measured value over solar zenith
                    < 80 deg), the six again for ``r`` as ``reference_*``, and
                    ``skill = 1 - rmse / reference_rmse`` (forecast skill of the Solar
                    Forecast Arbiter; Marquez and Coimbra 2012)
pearson             ``pearson`` (seed eq. 7.2) of (f, o) and ``reference_pearson`` of (r, o)
spearman            ``spearman`` (seed eq. 7.3: Pearson of fractional ranks) and
                    ``reference_spearman``; exact ranks from merged value tables and a
                    second pass
dispersion          Euclidean dispersion about the 1:1 line (eq. 7.4 with ``(a, b, c) =
                    (1, -1, 0)``): ``mad_1to1 = mean(D)``, ``rmsd_1to1 = sqrt(mean(D**2))``
                    with ``D = |f - o| / sqrt(2)``, and ``reference_mad_1to1`` etc.
dispersion_p5p95    Euclidean dispersion about the reference line through ``(0, P5(o))`` and
                    ``(1, P95(o))`` (section 7.3.7: forecast clear fraction ``f`` against
                    measured clear-sky index ``o``): ``p5, p95, mad_p5p95, rmsd_p5p95``; the
                    percentiles are exact (merged value tables, numpy's linear rule), the MAD
                    takes a second pass
contingency         the binary nowcast table 6.2: measured (``observed_kt``) and forecast
                    (``forecast_kt``) conditions, cloudy when ``kt <= 0.7``, for samples with
                    ``0.2 <= cloud_fraction <= 0.8``: ``clr_clr, clr_cld, cld_clr, cld_cld``
                    (fractions of the measured clear / cloudy counts, measured first),
                    ``clr_m, cld_m`` (counts) and ``fraction_correct``
==================  =====================================================================

Every value is a plain number in the units of the inputs or a fraction (never percent); an
undefined value (no samples, zero variance, a zero or negative ``<o>``, a zero reference RMSE) is
NaN, never zero.

References
----------
Urquhart, B. (2014). Development of a sky imaging system for short-term solar power forecasting.
PhD dissertation, UC San Diego (sections 6.3.1, 6.5.2.1, 7.3.5-7.3.7; table 6.2).
Marquez, R., Coimbra, C. F. M. (2012). Proposed metric for evaluation of solar forecasting
models. J. Sol. Energy Eng. 135(1), 011016. doi:10.1115/1.4007496
Zhang, J. et al. (2015). A suite of metrics for assessing the performance of solar power
forecasting. Solar Energy 111, 157-175. doi:10.1016/j.solener.2014.10.016
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["MetricGroup", "GROUPS", "F", "O", "EF", "AEF", "R", "ER", "AER"]

# columns of the core moments block
F, O, EF, AEF, R, ER, AER = range(7)  # noqa: E741 - f, o, r as in the formulas
SQRT2 = math.sqrt(2.0)
NAN = float("nan")


@dataclass(frozen=True)
class MetricGroup:
    """A named set of metrics computed from merged state.

    Attributes
    ----------
    name : str
        Registry name.
    blocks : frozenset of str
        State blocks it needs: ``core`` (moments of f, o, errors), ``tables`` (value tables of
        f, o, r), ``contingency`` (counts of table 6.2).
    second_pass : bool
        Whether it needs sums from a second pass over the data (exact ranks, distances about a
        line known only after the first pass).
    outputs : tuple of str
        The metric names it produces.
    finish : callable
        ``finish(key_state, second_sums, spec) -> {name: float}``.
    doc : str
        One line for help texts.
    """

    name: str
    blocks: frozenset
    second_pass: bool
    outputs: tuple[str, ...]
    finish: Callable[..., dict[str, float]]
    doc: str


def _div(a: float, b: float) -> float:
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return NAN
    return a / b


def _errors_of(ks: Any, ef: int, aef: int, prefix: str) -> dict[str, float]:
    m = ks.core
    if m is None or m.n == 0:
        vals = dict.fromkeys(("mbe", "mae", "rmse", "nmbe", "nmae", "nrmse"), NAN)
    else:
        mbe = float(m.mean[ef])
        mae = float(m.mean[aef])
        rmse = math.sqrt(max(m.mean_square(ef), 0.0))
        mean_o = float(m.mean[O])
        norm = mean_o if mean_o > 0 else NAN
        vals = {"mbe": mbe, "mae": mae, "rmse": rmse, "nmbe": _div(mbe, norm),
                "nmae": _div(mae, norm), "nrmse": _div(rmse, norm)}
    return {prefix + k: v for k, v in vals.items()}


def _finish_errors(ks, ss, spec) -> dict[str, float]:
    out = _errors_of(ks, EF, AEF, "")
    out["mean_observed"] = float(ks.core.mean[O]) if ks.core is not None and ks.core.n else NAN
    if spec.reference:
        out.update(_errors_of(ks, ER, AER, "reference_"))
        out["skill"] = 1.0 - _div(out["rmse"], out["reference_rmse"])
    else:
        out.update({f"reference_{k}": NAN for k in ("mbe", "mae", "rmse", "nmbe", "nmae",
                                                     "nrmse")})
        out["skill"] = NAN
    return out


def _finish_pearson(ks, ss, spec) -> dict[str, float]:
    m = ks.core
    if m is None:
        return {"pearson": NAN, "reference_pearson": NAN}
    return {"pearson": m.corr(F, O),
            "reference_pearson": m.corr(R, O) if spec.reference else NAN}


def _spearman(tab_x, tab_o, s_xo: float) -> float:
    if tab_x is None or tab_o is None or tab_o.n < 2:
        return NAN
    den = tab_x.centred_rank_ss() * tab_o.centred_rank_ss()
    if not den > 0:
        return NAN
    return float(min(1.0, max(-1.0, s_xo / math.sqrt(den))))


def _finish_spearman(ks, ss, spec) -> dict[str, float]:
    tabs = ks.tables
    out = {"spearman": _spearman(tabs.get("forecast"), tabs.get("observed"), ss["rank_fo"])}
    out["reference_spearman"] = (_spearman(tabs.get("reference"), tabs.get("observed"),
                                           ss["rank_ro"]) if spec.reference else NAN)
    return out


def _finish_dispersion(ks, ss, spec) -> dict[str, float]:
    m = ks.core
    out = {}
    for prefix, ef, aef, use in (("", EF, AEF, True), ("reference_", ER, AER, spec.reference)):
        if m is None or m.n == 0 or not use:
            out[prefix + "mad_1to1"] = out[prefix + "rmsd_1to1"] = NAN
        else:
            out[prefix + "mad_1to1"] = float(m.mean[aef]) / SQRT2
            out[prefix + "rmsd_1to1"] = math.sqrt(max(m.mean_square(ef), 0.0)) / SQRT2
    return out


def p5p95_line(tab_o) -> tuple[float, float, float, float, float]:
    """``(a, b, c, p5, p95)`` of the line ``a x + b y + c = 0`` through ``(0, P5)`` and
    ``(1, P95)`` of the observations' table (section 7.3.7)."""
    p5, p95 = tab_o.percentile(5.0), tab_o.percentile(95.0)
    return p95 - p5, -1.0, p5, p5, p95


def _finish_p5p95(ks, ss, spec) -> dict[str, float]:
    m = ks.core
    tab_o = ks.tables.get("observed")
    if m is None or m.n == 0 or tab_o is None or tab_o.n == 0:
        return {"p5": NAN, "p95": NAN, "mad_p5p95": NAN, "rmsd_p5p95": NAN}
    a, b, c, p5, p95 = p5p95_line(tab_o)
    d = math.hypot(a, b)
    mean_l = a * m.mean[F] + b * m.mean[O] + c
    var_l = (a * a * m.m2[F, F] + b * b * m.m2[O, O] + 2 * a * b * m.m2[F, O]) / m.n
    return {"p5": p5, "p95": p95, "mad_p5p95": ss["abs_line"] / m.n / d,
            "rmsd_p5p95": math.sqrt(max(var_l + mean_l ** 2, 0.0)) / d}


def _finish_contingency(ks, ss, spec) -> dict[str, float]:
    cc, cd, dc, dd = (int(v) for v in ks.contingency)
    clr_m, cld_m = cc + cd, dc + dd
    return {"clr_clr": _div(cc, clr_m), "clr_cld": _div(cd, clr_m),
            "cld_clr": _div(dc, cld_m), "cld_cld": _div(dd, cld_m),
            "clr_m": float(clr_m), "cld_m": float(cld_m),
            "fraction_correct": _div(cc + dd, clr_m + cld_m)}


GROUPS: tuple[MetricGroup, ...] = (
    MetricGroup("errors", frozenset({"core"}), False,
                ("mbe", "mae", "rmse", "nmbe", "nmae", "nrmse", "mean_observed",
                 "reference_mbe", "reference_mae", "reference_rmse", "reference_nmbe",
                 "reference_nmae", "reference_nrmse", "skill"),
                _finish_errors,
                "MBE, MAE, RMSE, normalised by the mean observation, of forecast and "
                "reference; skill 1 - RMSE/RMSE_ref"),
    MetricGroup("pearson", frozenset({"core"}), False, ("pearson", "reference_pearson"),
                _finish_pearson, "Pearson correlation with the observations (eq. 7.2)"),
    MetricGroup("spearman", frozenset({"core", "tables"}), True,
                ("spearman", "reference_spearman"), _finish_spearman,
                "Spearman correlation of fractional ranks (eq. 7.3), exact, two passes"),
    MetricGroup("dispersion", frozenset({"core"}), False,
                ("mad_1to1", "rmsd_1to1", "reference_mad_1to1", "reference_rmsd_1to1"),
                _finish_dispersion, "Euclidean dispersion about the 1:1 line (eq. 7.4)"),
    MetricGroup("dispersion_p5p95", frozenset({"core", "tables"}), True,
                ("p5", "p95", "mad_p5p95", "rmsd_p5p95"), _finish_p5p95,
                "Euclidean dispersion about the P5-P95 reference line (section 7.3.7)"),
    MetricGroup("contingency", frozenset({"contingency"}), False,
                ("clr_clr", "clr_cld", "cld_clr", "cld_cld", "clr_m", "cld_m",
                 "fraction_correct"), _finish_contingency,
                "Binary clear/cloudy nowcast contingency of table 6.2"),
)
