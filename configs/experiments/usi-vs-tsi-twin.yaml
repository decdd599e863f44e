# The seed's chapter 7 comparison on the twin, blind: a USI-like HDR fisheye and a TSI-like
# camera with shadowband side by side in a 48 MW plant (configs/twin/compare-usi-tsi.yaml),
# partly cloudy November days; nothing of the twin's truth is read (docs/FORECAST.md,
# "Blind comparison"). Render the calibration day and the comparison days into one archive:
#   skycast twin generate configs/twin/compare-sun-track.yaml --start 2014-11-02 --days 1 \
#       --out archive/compare.zarr
#   skycast twin generate configs/twin/compare-usi-tsi.yaml --start 2014-11-03 --days 2 \
#       --out archive/compare.zarr
# calibrate the USI from its own images of the clear day:
#   skycast calibrate --archive archive/compare.zarr --site twin-plant --instrument usi \
#       --start 2014-11-02 --end 2014-11-02
# then: skycast compare configs/experiments/usi-vs-tsi-twin.yaml --out out/compare-usi-tsi
# (or each instrument in its own process with bench/compare_forecasts.py, then
# configs/experiments/usi-vs-tsi-twin-eval.yaml). The scene has seven days (--days 7, end:
# 2014-11-09); the documented run used the first two (machine time).
# The truth-assisted upper bound: configs/experiments/usi-vs-tsi-twin-truth.yaml.
id: usi-vs-tsi-twin
description: >-
  Blind: USI-like HDR fisheye against a TSI-like camera with shadowband on simulated partly
  cloudy days; forecasts of the plant's clear-sky index of power (eq. 7.1a), 0-15 min at 30 s,
  issued at every image (the same issue times for both). The USI through its calibration
  fitted by `skycast calibrate` to the sun in its own images of a clear day; the TSI through
  the nominal geometry of its instrument config (its shadowband hides the sun, so it cannot
  be calibrated that way) with its shadowband masked from that geometry; detection by each
  instrument's method (learned_hdr for the HDR camera, rbr for the 8-bit TSI); cloud height
  from the ceilometer; each camera its own motion through its own geometry.
archive: archive/compare.zarr
site: twin-plant
domain: twin-plant
start: 2014-11-03
end: 2014-11-04
targets: [plant]
variable: kt
reference: persistence
prepare: [detect, motion]
instruments:
  # detection where the class product is missing: each camera with the method that scored best
  # on the detection acceptance days (docs/DETECT.md): learned_hdr (HDR), rbr (8-bit JPEG)
  - {label: USI, instrument: usi, camera: calibration, classes: product,
     detect_method: learned_hdr, height: ceilometer}
  - {label: TSI, instrument: tsi, camera: nominal, classes: product, detect_method: rbr,
     height: ceilometer}
