# The months-long blind comparison of configs/nightly/twin-months.yaml: verify and compare the
# forecasts `skycast reprocess` stored (run_forecast: false, nothing prepared here), day by day
# into per-hour block sums (skycast.verify.compare.compare_accumulate), the intervals computed
# once over all days. bench/months.py writes a copy with its archive URL and days:
#   skycast compare configs/experiments/usi-vs-tsi-twin-months.yaml --out out/compare-months
id: usi-vs-tsi-twin-months
description: >-
  Blind: USI-like HDR fisheye against a TSI-like camera with shadowband, both through the
  nominal geometry of their instrument configs, over 60 simulated November-December days of the
  reduced months scene (64 px images every 2 min, 40 min a day); forecasts of the plant's
  clear-sky index of power (eq. 7.1a) issued every 240 s, 0-14 min every 2 min, against persistence.
archive: archive/months.zarr
site: twin-plant
domain: twin-plant-coarse
start: 2014-11-03
end: 2015-01-01
targets: [plant]
variable: kt
reference: persistence
issue_every_s: 240
# the scene's images and pyranometer records are 120 s apart: horizons every 120 s to 14 min
max_horizon_s: 840
step_s: 120
table_horizons_s: [120, 360, 600, 840]
scatter_horizons_s: [0, 600]
prepare: []
run_forecast: false
instruments:
  - {label: USI, instrument: usi, camera: nominal, classes: product, height: ceilometer}
  - {label: TSI, instrument: tsi, camera: nominal, classes: product, height: ceilometer}
