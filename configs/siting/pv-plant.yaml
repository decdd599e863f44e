# Siting study on a ~20 MW PV plant's combiner boxes (jranalli/solarspatialtools demos/data,
# BSD-3): 221 boxes at 10 s, five one-hour high-variability windows, values normalised.
# Candidate 'sites' are the four quadrants of the plant (split at the median east and north
# positions); each site's output is the mean of its boxes, scaled so that the largest value of
# any selected box means full capacity. The windows are joined with one-day gaps: no ramp
# spans two windows.
id: pv-plant-quadrants
description: capacity over four quadrants of a PV plant, 10 s ramps
source:
  kind: sensor_file
  path: ../../../shared/data/irradiance/pv-plant/sample_plant_1.h5
  format: pv-plant
  variable: normalised_power
sites:
  - id: NW
    stations: ["CMB-01-01", "CMB-01-02", "CMB-02-01", "CMB-02-02", "CMB-02-03", "CMB-02-04", "CMB-02-05", "CMB-02-06", "CMB-02-07", "CMB-02-08", "CMB-03-01", "CMB-03-02", "CMB-03-03", "CMB-03-04", "CMB-03-05", "CMB-03-06", "CMB-03-07", "CMB-03-08", "CMB-04-01", "CMB-04-02", "CMB-04-03", "CMB-04-06", "CMB-04-07", "CMB-05-01", "CMB-05-02", "CMB-05-03", "CMB-05-06", "CMB-05-07", "CMB-08-01", "CMB-08-02", "CMB-08-03", "CMB-08-04", "CMB-08-05", "CMB-08-06", "CMB-08-07", "CMB-08-08", "CMB-08-09", "CMB-09-01", "CMB-09-02", "CMB-09-03", "CMB-09-04", "CMB-09-05", "CMB-09-06", "CMB-09-07", "CMB-09-08", "CMB-09-09", "CMB-10-01", "CMB-10-02", "CMB-10-03", "CMB-10-06", "CMB-10-07", "CMB-11-01", "CMB-11-02", "CMB-11-03", "CMB-11-06", "CMB-11-07"]
  - id: NE
    stations: ["CMB-01-03", "CMB-01-04", "CMB-01-05", "CMB-01-06", "CMB-01-07", "CMB-04-04", "CMB-04-05", "CMB-04-08", "CMB-04-09", "CMB-05-04", "CMB-05-05", "CMB-05-08", "CMB-05-09", "CMB-06-01", "CMB-06-02", "CMB-06-03", "CMB-06-04", "CMB-06-05", "CMB-06-06", "CMB-06-07", "CMB-06-08", "CMB-06-09", "CMB-07-01", "CMB-07-02", "CMB-07-03", "CMB-07-04", "CMB-07-05", "CMB-07-06", "CMB-07-07", "CMB-07-08", "CMB-07-09", "CMB-10-04", "CMB-10-05", "CMB-10-08", "CMB-10-09", "CMB-11-04", "CMB-11-05", "CMB-11-08", "CMB-11-09", "CMB-12-01", "CMB-12-02", "CMB-12-03", "CMB-12-04", "CMB-12-05", "CMB-12-06", "CMB-12-07", "CMB-12-08", "CMB-12-09", "CMB-13-01", "CMB-13-02", "CMB-13-03", "CMB-13-04", "CMB-13-05", "CMB-13-06", "CMB-13-07", "CMB-13-08", "CMB-13-09"]
  - id: SW
    stations: ["CMB-14-01", "CMB-14-02", "CMB-14-03", "CMB-14-04", "CMB-14-05", "CMB-14-06", "CMB-14-07", "CMB-14-08", "CMB-14-09", "CMB-15-01", "CMB-15-02", "CMB-15-03", "CMB-15-04", "CMB-15-05", "CMB-15-06", "CMB-15-07", "CMB-15-08", "CMB-15-09", "CMB-16-01", "CMB-16-02", "CMB-16-03", "CMB-16-06", "CMB-16-07", "CMB-17-01", "CMB-17-02", "CMB-17-03", "CMB-17-06", "CMB-17-07", "CMB-20-01", "CMB-20-02", "CMB-20-03", "CMB-20-04", "CMB-20-05", "CMB-20-06", "CMB-20-07", "CMB-20-08", "CMB-20-09", "CMB-21-01", "CMB-21-02", "CMB-21-03", "CMB-21-04", "CMB-21-05", "CMB-21-06", "CMB-21-07", "CMB-21-08", "CMB-21-09", "CMB-22-01", "CMB-22-02", "CMB-22-05", "CMB-22-06", "CMB-23-01", "CMB-23-02", "CMB-23-06", "CMB-23-07"]
  - id: SE
    stations: ["CMB-16-04", "CMB-16-05", "CMB-16-08", "CMB-16-09", "CMB-17-04", "CMB-17-05", "CMB-17-08", "CMB-17-09", "CMB-18-01", "CMB-18-02", "CMB-18-03", "CMB-18-04", "CMB-18-05", "CMB-18-06", "CMB-18-07", "CMB-18-08", "CMB-18-09", "CMB-19-01", "CMB-19-02", "CMB-19-03", "CMB-19-04", "CMB-19-05", "CMB-19-06", "CMB-19-07", "CMB-19-08", "CMB-19-09", "CMB-22-03", "CMB-22-04", "CMB-22-07", "CMB-22-08", "CMB-22-09", "CMB-23-03", "CMB-23-04", "CMB-23-05", "CMB-23-08", "CMB-23-09", "CMB-24-01", "CMB-24-02", "CMB-24-03", "CMB-24-04", "CMB-24-05", "CMB-24-06", "CMB-24-07", "CMB-24-08", "CMB-24-09", "CMB-25-01", "CMB-25-02", "CMB-25-03", "CMB-25-04", "CMB-25-05", "CMB-25-06", "CMB-25-07", "CMB-25-08", "CMB-25-09"]
power: {capacity_kw: 2000}
ramps: {dt_s: 10}
study:
  percentiles: [99, 99.9]
  min_percentiles: [99, 99.9]
  population: 100
  generations: 200
  grid_check: true
