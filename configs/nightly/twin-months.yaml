# The months-long instrument comparison on a cluster (bench/months.py, docs/NIGHTLY.md "Months
# on a cluster"): the twin PV plant with a USI-like HDR fisheye and a TSI-like camera
# (configs/twin/compare-usi-tsi-months.yaml, reduced: 64 px images every 2 min, 40 min a day),
# every solar day ingested (rendered), detected, its motion estimated and both cameras forecast
# over the coarse plant domain, issues every 240 s; then `skycast compare
# configs/experiments/usi-vs-tsi-twin-months.yaml` verifies and compares them over all days.
# Blind: no calibration stage (a 40-minute cloudy window has too few sun positions), so both
# cameras map through the nominal geometry of their instrument configs; nothing of the twin's
# truth is read.
#   skycast reprocess --archive s3://bucket/months.zarr --config configs/nightly/twin-months.yaml \
#       --start 2014-11-03 --end 2015-01-01 --engine prefect --dask-address tcp://scheduler:8786
sites:
  - id: twin-plant
    sources:
      - {kind: twin, scene: twin/compare-usi-tsi-months.yaml}
    options:
      forecast: {domain: twin-plant-coarse, instruments: [usi, tsi], issue_every_s: 240,
                 height: ceilometer}
stages: [ingest, detect, motion, forecast, report]
