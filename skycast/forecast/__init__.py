"""Forecasts of irradiance and power (seed chapter 6).

``skycast.forecast.baselines``: persistence (section 6.5.2.1) and smart persistence, the
clear-sky GHI they carry (pvlib Ineichen-Perez); ``skycast.forecast.kt_modes``: the clear-sky
index modes of recent measurements (section 6.4); ``skycast.forecast.series``: window means of
measurement series; ``skycast.forecast.interface``: the registries.
"""

from skycast.forecast import baselines as baselines  # registers the baseline methods
