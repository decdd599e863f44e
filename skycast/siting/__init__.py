"""PV siting Pareto study (seed appendix A): power, ramps, NSGA-II, scenarios."""
