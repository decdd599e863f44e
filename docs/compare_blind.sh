#!/usr/bin/env bash
# The blind USI-vs-TSI comparison and its truth-assisted upper bound, end to end
# (docs/FORECAST.md, "Blind comparison"). Every step is a documented command. The seven days
# are processed in seven copies of one archive, one day and one process per copy (no two
# writers on one archive; seven low-priority processes get more of a shared machine than one),
# and compared as one by merging their per-hour block states (docs/compare_merge.py).
# Logs go to out/logs/compare-*; the comparisons to out/compare-usi-tsi (blind) and
# out/compare-usi-tsi-truth (upper bound). Run from the repository root:
#
#   bash docs/compare_blind.sh            # all steps
#   bash docs/compare_blind.sh forecast   # from the forecasts on (parts rendered, USI calibrated)
#   bash docs/compare_blind.sh eval       # only the two comparisons of the stored forecasts
#
# NICE (default 15) lowers the priority of every step on a shared machine.
set -euo pipefail
NICE=${NICE:-15}
PY=${PY:-.venv/bin/python}
SK=${SK:-.venv/bin/skycast}
ARC=archive/compare.zarr
PARTS=(d3:2014-11-03:2014-11-03 d4:2014-11-04:2014-11-04 d5:2014-11-05:2014-11-05
       d6:2014-11-06:2014-11-06 d7:2014-11-07:2014-11-07 d8:2014-11-08:2014-11-08
       d9:2014-11-09:2014-11-09)
from=${1:-render}
mkdir -p out/logs
run() { echo "+ $*" >&2; nice -n "$NICE" "$@"; }
ndays() { echo $(( ( $(date -ud "$2" +%s) - $(date -ud "$1" +%s) ) / 86400 + 1 )); }

if [ "$from" = render ]; then
  # a clear day for the USI's sun-based calibration; the USI calibrated from its own images of
  # it (the TSI is not: its shadowband hides the sun)
  run "$SK" twin generate configs/twin/compare-sun-track.yaml --start 2014-11-02 --days 1 \
      --out "$ARC" --engine local --json > out/logs/compare-render-sun.json
  run "$SK" calibrate --archive "$ARC" --site twin-plant --instrument usi \
      --start 2014-11-02 --end 2014-11-02 --json > out/logs/compare-calibrate.json
  # evaluation only (reads truth_camera): each geometry against the twin's true camera
  run "$PY" docs/compare_geometry_error.py "$ARC" --site twin-plant --height-m 1600 \
      --camera usi=calibration --camera tsi=nominal --camera usi=nominal \
      > out/logs/compare-geometry.json
  # one copy per part (each holds the calibration), the comparison days rendered into it (the
  # reduced scene: 60-s images, 17:30-19:30 UTC)
  for p in "${PARTS[@]}"; do
    IFS=: read -r k s e <<< "$p"
    rm -rf "archive/compare-$k.zarr" && cp -r "$ARC" "archive/compare-$k.zarr"
    run "$SK" twin generate configs/twin/compare-usi-tsi-reduced.yaml --start "$s" \
        --days "$(ndays "$s" "$e")" --out "archive/compare-$k.zarr" --engine local --json \
        > "out/logs/compare-render-$k.json" &
  done
  wait
  from=forecast
fi

if [ "$from" = forecast ]; then
  # per part: the USI blind (detection, motion, forecast) then its truth-assisted motion and
  # forecast (truth-named products, the blind cloud classes; the TSI's nominal geometry is its
  # true camera in this scene), beside the TSI blind. Two writers on one archive: a run that
  # the other writer's commit stopped ("changed by another writer ... run again") is run again.
  one() {  # experiment label part start end
    local log="out/logs/compare-$3-$1-$2"
    for try in 1 2 3; do
      if run "$PY" bench/compare_forecasts.py "configs/experiments/$1.yaml" "$2" \
          --archive "archive/compare-$3.zarr" --start "$4" --end "$5" > "$log.json" \
          2> "$log.err"; then return 0; fi
      sleep 15
    done
    return 1
  }
  for p in "${PARTS[@]}"; do
    IFS=: read -r k s e <<< "$p"
    ( one usi-vs-tsi-twin USI "$k" "$s" "$e" && one usi-vs-tsi-twin-truth USI "$k" "$s" "$e" ) &
    ( sleep 30; one usi-vs-tsi-twin TSI "$k" "$s" "$e" ) &
  done
  wait
  from=eval
fi

if [ "$from" = eval ]; then
  args=()
  for p in "${PARTS[@]}"; do
    IFS=: read -r k s e <<< "$p"
    args+=(--part "archive/compare-$k.zarr:$s:$e")
  done
  run "$PY" docs/compare_merge.py configs/experiments/usi-vs-tsi-twin-eval.yaml "${args[@]}" \
      --out out/compare-usi-tsi > out/logs/compare-eval.json
  run "$PY" docs/compare_merge.py configs/experiments/usi-vs-tsi-twin-truth-eval.yaml \
      "${args[@]}" --out out/compare-usi-tsi-truth > out/logs/compare-truth-eval.json
  run "$PY" docs/compare_intervals.py out/compare-usi-tsi out/compare-usi-tsi-truth
fi
