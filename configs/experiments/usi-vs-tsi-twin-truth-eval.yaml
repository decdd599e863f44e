# TRUTH-ASSISTED UPPER BOUND of configs/experiments/usi-vs-tsi-twin.yaml: the same archive,
# days, instruments, detection (the blind class product: the class product is never computed
# from truth), heights and issue times, but the USI's motion and forecast map through the
# twin's TRUE camera model (camera: truth), so its calibration error, which the seed names as
# a main error source, is absent from the mapping (the TSI's nominal geometry already is its
# true camera in this scene). Its figures bound what the blind run could
# reach; they are not a measurement of the instruments. What it computes is stored under
# truth-named products (motion/<id>_truth, forecast/<id>_truth), so it shares the blind
# run's archive and its cloud classes:
#   python bench/compare_forecasts.py configs/experiments/usi-vs-tsi-twin-truth.yaml USI (and TSI)
# then: skycast compare configs/experiments/usi-vs-tsi-twin-truth-eval.yaml \
#     --out out/compare-usi-tsi-truth   (this file: run_forecast false, verify the stored forecasts)
id: usi-vs-tsi-twin-truth-eval
description: >-
  TRUTH-ASSISTED upper bound (truth_assisted: the USI's camera): USI-like HDR fisheye, mapped
  in motion and forecast through the twin's true camera model, against a TSI-like camera with
  shadowband through its nominal geometry (in this scene its true camera); otherwise as
  usi-vs-tsi-twin (its blind learned_hdr / rbr cloud
  classes, ceilometer height, the same issue times every 120 s).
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
  - {label: USI, instrument: usi, camera: truth, classes: product, detect_method: learned_hdr,
     height: ceilometer}
  # the TSI's nominal geometry is its true camera in this scene (no rotation or tilt:
  # docs/compare_geometry_error.py gives 0.000 deg), so its truth-assisted run would repeat its
  # blind one; it is compared through the blind products
  - {label: TSI, instrument: tsi, camera: nominal, classes: product, detect_method: rbr,
     height: ceilometer}
