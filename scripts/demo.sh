#!/usr/bin/env bash
# The main job on a built-in synthetic row, from a fresh clone:
# installs the dependencies (Debian packages), builds, synthesises a row
# (both sides, with exact ground truth), runs scripts/run_row.sh on it and
# prints the per-tree table beside the ground truth and the path of
# report.html.
#   scripts/demo.sh [DEMO_DIR]        (default: ./demo)
# Environment: PRESET, SEED (1), BUILD_DIR, JOBS.
#   PRESET=quick (default): the `tiny` preset's 4 trees at 640x480, 20 frames
#     per side: the whole demo, build included, took 9 min 39 s from a
#     clean clone on an idle 2-core machine (ccache off). Its camera passes low only, so no tree top is seen: heights
#     are reported as top_not_observed and canopy volumes are partial (a
#     high pass with 24 frames per side left the mapper without a model);
#   PRESET=default: the `default` row (8 trees, 200 frames per side), the
#     benchmark's row: its stock COLMAP SfM alone takes 12-21 minutes per
#     side on 2 cores (bench/RESULTS.md), about 45 minutes in all;
#   PRESET=tiny | row30: those presets as they are.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
DEMO=$(realpath -m "${1:-$ROOT/demo}")
PRESET=${PRESET:-quick}
SEED=${SEED:-1}
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
export BUILD_DIR
t0=$(date +%s)

# The demo needs the treemorph CLI only; scripts/test.sh builds the tests.
TARGET=treemorph scripts/build.sh
TREEMORPH=$BUILD_DIR/treemorph
export TREEMORPH

ROW=$DEMO/row-$PRESET-s$SEED
WS=$DEMO/workspace-$PRESET-s$SEED
if [ ! -f "$ROW/ground_truth.json" ]; then
  echo "demo: synthesising the $PRESET row (seed $SEED) into $ROW"
  if [ "$PRESET" = quick ]; then
    SYNTH=(--preset tiny --width 640 --height 480 --frames_per_side 20)
  else
    SYNTH=(--preset "$PRESET")
  fi
  "$TREEMORPH" synth "${SYNTH[@]}" --seed "$SEED" --output "$ROW"
fi
scripts/run_row.sh "$ROW" "$WS"

echo
echo "demo: per-tree measurements against the ground truth"
"$TREEMORPH" evaluate_measurements --measurements "$WS/measurements.csv" \
  --ground_truth "$ROW/ground_truth.json"
if [ "$PRESET" = quick ]; then
  echo "demo: (the quick row's low camera never sees the tree tops: heights are"
  echo "demo:  flagged top_not_observed, volumes cover the observed canopy only;"
  echo "demo:  PRESET=default scripts/demo.sh measures all of it, in about 45 min)"
fi
echo
echo "demo: report: $WS/report.html"
echo "demo: measurements: $WS/measurements.csv"
echo "demo: finished in $(( $(date +%s) - t0 )) s"
