# PV siting Pareto study (seed appendix A) on the HOPE-Melpitz pyranometer network:
# 50 pyranometers at 1 Hz over about 2 x 2 km, 2013-09-08 09:15-10:15 UTC, broken cumulus
# (Macke et al. 2017, ACP 17, 4887; data as redistributed in jranalli/solarspatialtools, BSD-3).
# Four candidate sites: the sensors farthest apart (farthest-point sampling of the UTM positions).
id: hope-melpitz-4
description: 2 MW over four spread-out HOPE-Melpitz pyranometers, 1 s ramps
source:
  kind: sensor_file
  path: ../../../shared/data/irradiance/hope-melpitz/hope_melpitz_1s.h5
  format: hope-melpitz
  variable: ghi
sites:
  - {id: p67, stations: ["67"]}
  - {id: p73, stations: ["73"]}
  - {id: p48, stations: ["48"]}
  - {id: p96, stations: ["96"]}
power:
  capacity_kw: 2000
  temp_air_c: 18
ramps:
  dt_s: 1
study:
  percentiles: [99, 99.5, 99.9, 99.99]
  two_percentile: [[99, 99.99]]
  min_percentiles: [99, 99.99]
  population: 100
  generations: 200
  seed: 1
  opt_energy_fraction: 0.97
  grid_check: true
