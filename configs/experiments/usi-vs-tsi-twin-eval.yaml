# configs/experiments/usi-vs-tsi-twin.yaml with run_forecast: false: verify and compare the
# forecasts stored by
#   python bench/compare_forecasts.py configs/experiments/usi-vs-tsi-twin.yaml USI &
#   python bench/compare_forecasts.py configs/experiments/usi-vs-tsi-twin.yaml TSI &
#   wait
# with: skycast compare configs/experiments/usi-vs-tsi-twin-eval.yaml --out out/compare-usi-tsi
id: usi-vs-tsi-twin-eval
description: >-
  Blind: USI-like HDR fisheye against a TSI-like camera with shadowband on simulated partly
  cloudy days; forecasts of the plant's clear-sky index of power (eq. 7.1a), 0-15 min at 30 s,
  issued every 120 s (the same issue times for both). The USI through its calibration
  fitted by `skycast calibrate` to the sun in its own images of a clear day; the TSI through
  the nominal geometry of its instrument config (its shadowband hides the sun, so it cannot
  be calibrated that way) with its shadowband masked from that geometry; detection by each
  instrument's method (learned_hdr for the HDR camera, rbr for the 8-bit TSI); cloud height
  from the ceilometer; each camera its own motion through its own geometry.
archive: archive/compare.zarr
site: twin-plant
domain: twin-plant
start: 2014-11-03
end: 2014-11-09
targets: [plant]
variable: kt
reference: persistence
issue_every_s: 120   # every second image of the reduced 60-s scene (machine time)
step_s: 60           # horizons 0-15 min every minute (machine time; the seed: 30 s)
prepare: []
run_forecast: false
instruments:
  # detection where the class product is missing: each camera with the method that scored best
  # on the detection acceptance days (docs/DETECT.md): learned_hdr (HDR), rbr (8-bit JPEG)
  - {label: USI, instrument: usi, camera: calibration, classes: product,
     detect_method: learned_hdr, height: ceilometer}
  - {label: TSI, instrument: tsi, camera: nominal, classes: product, detect_method: rbr,
     height: ceilometer}
