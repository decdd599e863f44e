"""Registry of verification metric groups (seed sections 6.3.1, 6.5.2.1, 7.3.5-7.3.7).

Call contract
-------------
Every entry is a :class:`skycast.verify.metrics.MetricGroup`. The accumulator
(:mod:`skycast.verify.accumulate`) collects, per group of samples (one forecast horizon
``horizon_s`` [s, whole seconds] and, optionally, one sky condition of
:mod:`skycast.verify.sky`), the state blocks the selected groups need from 1-D sample arrays of
equal length:

- ``forecast``, ``observed`` (required) and ``reference`` (the baseline's forecast for the same
  time and horizon) in one unit (W m-2, W or the clear-sky index [-]); a sample with a NaN in
  any of them is dropped and counted (``n_missing``);
- ``zenith_deg`` (optional): solar zenith at the valid time [deg]; samples at or beyond
  ``max_zenith_deg`` (80 deg, section 6.5.2.1) are left out and counted
  (``n_zenith_excluded``);
- ``cloud_fraction`` [-] or ``sky_condition`` codes (0 clear, 1 partly cloudy, 2 overcast, 255
  unclassified) to split by sky condition; ``cloud_fraction`` with ``forecast_kt`` and
  ``observed_kt`` [-] for the contingency of table 6.2.

A group's ``finish(key_state, second_sums, spec)`` turns the merged state of one sample group
into ``{metric: float}`` (NaN where undefined). Groups with ``second_pass=True`` also need the
sums of a second pass over the same samples (:func:`skycast.verify.accumulate.second_pass`).

Registered groups: ``errors``, ``pearson``, ``spearman``, ``dispersion``, ``dispersion_p5p95``,
``contingency`` (definitions in :mod:`skycast.verify.metrics`).
"""

from __future__ import annotations

from skycast.registry import Registry
from skycast.verify.metrics import GROUPS, MetricGroup

__all__ = ["METHODS", "get_method", "DEFAULT_METRICS"]

METHODS: Registry[MetricGroup] = Registry("verify", "verification metric group")
for _g in GROUPS:
    METHODS.add(_g.name, _g, doc=_g.doc)

#: the groups computed when none are named (those that need only forecast/observed/reference)
DEFAULT_METRICS = ("errors", "pearson", "spearman", "dispersion")


def get_method(name: str) -> MetricGroup:
    """The metric group registered under ``name`` (unknown names list the valid ones)."""
    return METHODS.get(name)
