# The seed's chapter 7 comparison on the twin, blind: a USI-like HDR fisheye and a TSI-like
# camera with shadowband side by side in a 48 MW plant, seven partly cloudy November days;
# nothing of the twin's truth is read (docs/FORECAST.md, "Blind comparison", has every command).
# Render the calibration day and the comparison days into one archive (the documented run used
# the reduced scene compare-usi-tsi-reduced.yaml, 60-s images 17:30-19:30 UTC, for machine
# time; compare-usi-tsi.yaml is the full one, 30-s images 17:30-20:30 UTC):
#   skycast twin generate configs/twin/compare-sun-track.yaml --start 2014-11-02 --days 1 \
#       --out archive/compare.zarr
#   skycast twin generate configs/twin/compare-usi-tsi-reduced.yaml --start 2014-11-03 --days 7 \
#       --out archive/compare.zarr
# calibrate the USI from its own images of the clear day:
#   skycast calibrate --archive archive/compare.zarr --site twin-plant --instrument usi \
#       --start 2014-11-02 --end 2014-11-02
# then: skycast compare configs/experiments/usi-vs-tsi-twin.yaml --out out/compare-usi-tsi
# (or each instrument in its own process with bench/compare_forecasts.py, then
# configs/experiments/usi-vs-tsi-twin-eval.yaml). Issues every 120 s, the same times for both.
# The truth-assisted upper bound: configs/experiments/usi-vs-tsi-twin-truth.yaml (same archive:
# what it computes from truth is stored under truth-named products).
id: usi-vs-tsi-twin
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
prepare: [detect, motion]
instruments:
  # detection where the class product is missing: each camera with the method that scored best
  # on the detection acceptance days (docs/DETECT.md): learned_hdr (HDR), rbr (8-bit JPEG)
  - {label: USI, instrument: usi, camera: calibration, classes: product,
     detect_method: learned_hdr, height: ceilometer}
  - {label: TSI, instrument: tsi, camera: nominal, classes: product, detect_method: rbr,
     height: ceilometer}
