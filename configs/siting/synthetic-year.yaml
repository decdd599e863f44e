# The scale test of the siting study: one synthetic year of 3 s GHI at four sites laid out like
# the seed's table A.1 (Lanai), from the documented generator skycast.siting.synthetic
# (10 512 000 samples per site). bench/siting.py runs it; the command line accepts it too.
id: synthetic-year
description: seed-like four-site year at 3 s from the stochastic generator
source:
  kind: synthetic
  days: 365
  step_s: 3
  start: "2010-06-01"
  latitude: 20.8
  longitude: -156.9
  seed: 0
sites:
  - {id: CC, stations: [CC]}
  - {id: WW, stations: [WW]}
  - {id: CL, stations: [CL]}
  - {id: LO, stations: [LO]}
power: {capacity_kw: 2000, temp_air_c: 25}
ramps: {dt_s: 3}
study:
  percentiles: [99, 99.9, 99.99, 99.999]
  two_percentile: [[99, 99.99]]
  min_percentiles: [99, 99.99]
  population: 100
  generations: 200
  opt_energy_fraction: 0.97
