# TRUTH-ASSISTED (the USI through the twin's true camera model); figures in FORECAST.md from the
# earlier archive.
# usi-vs-tsi-twin.yaml with the ray trace's nowcast anchor (docs/FORECAST.md, method step 4).
# The seed's chapter 7 comparison on the twin: a USI-like HDR fisheye and a TSI-like camera with
# shadowband side by side in a 48 MW plant (configs/twin/compare-usi-tsi.yaml), seven partly
# cloudy November days. Render the archive once:
#   skycast twin generate configs/twin/compare-usi-tsi.yaml --start 2014-11-03 --days 7 \
#       --out archive/compare.zarr
# then: skycast compare configs/experiments/usi-vs-tsi-twin.yaml --out out/compare-usi-tsi
# (configs/experiments/usi-vs-tsi-twin-anchored.yaml: the same with the ray trace's nowcast
# anchor; it rewrites the same forecast products)
id: usi-vs-tsi-twin-anchored
description: >-
  USI-like HDR fisheye against a TSI-like camera with shadowband on seven simulated partly
  cloudy days; forecasts of the plant's clear-sky index of power (eq. 7.1a), 0-15 min at 30 s.
  Both cameras use their detection-stage cloud classes, the ceilometer's cloud height and their
  own motion; the USI its true camera model, the TSI the nominal geometry of its instrument
  config (a TSI cannot be calibrated from the sun: its shadowband hides it).
archive: archive/compare.zarr
site: twin-plant
domain: twin-plant
start: 2014-11-03
end: 2014-11-09
targets: [plant]
variable: kt
reference: persistence
prepare: [detect, motion]
instruments:
  - {label: USI, instrument: usi, camera: truth, classes: product, detect_method: learned_hdr,
     method_options: {nowcast_anchor: true}}
  - {label: TSI, instrument: tsi, camera: nominal, classes: product, detect_method: rbr,
     method_options: {nowcast_anchor: true}}
