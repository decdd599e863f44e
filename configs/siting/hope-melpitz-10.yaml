# Ten spread-out HOPE-Melpitz pyranometers (farthest-point sampling); see hope-melpitz.yaml.
id: hope-melpitz-10
description: 2 MW over ten spread-out HOPE-Melpitz pyranometers, 1 s ramps
source:
  kind: sensor_file
  path: ../../../shared/data/irradiance/hope-melpitz/hope_melpitz_1s.h5
  format: hope-melpitz
sites:
  - {id: p67, stations: ["67"]}
  - {id: p73, stations: ["73"]}
  - {id: p48, stations: ["48"]}
  - {id: p96, stations: ["96"]}
  - {id: p58, stations: ["58"]}
  - {id: p18, stations: ["18"]}
  - {id: p60, stations: ["60"]}
  - {id: p38, stations: ["38"]}
  - {id: p70, stations: ["70"]}
  - {id: p71, stations: ["71"]}
power: {capacity_kw: 2000, temp_air_c: 18}
ramps: {dt_s: 1}
study:
  percentiles: [99, 99.9]
  min_percentiles: [99, 99.9]
  population: 100
  generations: 200
