# TRUTH-ASSISTED UPPER BOUND of configs/experiments/usi-vs-tsi-twin.yaml: the same days,
# instruments, detection, heights and issue times, but both cameras map through the twin's
# TRUE camera model (camera: truth; detection, motion and forecast), so the calibration error
# that the seed names as a main error source is absent. Its figures bound what the blind run
# could reach; they are not a measurement of the instruments. Run it on a copy of the archive
# made before any product is written (it writes the same product names):
#   cp -r archive/compare.zarr archive/compare-truth.zarr
#   python bench/compare_forecasts.py configs/experiments/usi-vs-tsi-twin-truth.yaml USI (and TSI),
#   then: skycast compare configs/experiments/usi-vs-tsi-twin-truth-eval.yaml --out out/compare-usi-tsi-truth
# (this file: run_forecast false, verify the stored forecasts)
id: usi-vs-tsi-twin-truth-eval
description: >-
  TRUTH-ASSISTED upper bound (truth_assisted: camera of both instruments): USI-like HDR fisheye
  against a TSI-like camera with shadowband, each through the twin's true camera model;
  otherwise as usi-vs-tsi-twin (learned_hdr / rbr detection, ceilometer height, every image
  issued).
archive: archive/compare-truth.zarr
site: twin-plant
domain: twin-plant
start: 2014-11-03
end: 2014-11-04
targets: [plant]
variable: kt
reference: persistence
prepare: []
run_forecast: false
instruments:
  - {label: USI, instrument: usi, camera: truth, classes: product, detect_method: learned_hdr,
     height: ceilometer}
  - {label: TSI, instrument: tsi, camera: truth, classes: product, detect_method: rbr,
     height: ceilometer}
