#!/usr/bin/env bash
# The main job on a built-in synthetic row, from a fresh clone:
# installs the dependencies (Debian packages), builds, synthesises a row
# (both sides, with exact ground truth), runs scripts/run_row.sh on it and
# prints the per-tree table beside the ground truth and the path of
# report.html.
#   scripts/demo.sh [DEMO_DIR]        (default: ./demo)
# Environment: PRESET, SEED (1), BUILD_DIR, JOBS.
#   PRESET=quick (default): the `tiny` preset's 4 trees at 640x480 with the
#     high pass (60 frames per side, about half of them high), so every
#     tree's top and whole canopy are seen and every measurement (diameter,
#     height, the three volumes) is reported. With the fast SfM path the row
#     itself takes about 2 min 20 s on an idle 2-core machine (README);
#   PRESET=default: the `default` row (8 trees, 200 frames per side), the
#     benchmark's row: 10-20 minutes on 2 cores with the fast SfM path,
#     39-51 with `"reconstruct": {"sfm": "stock"}` (bench/RESULTS.md);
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
    SYNTH=(--preset tiny --width 640 --height 480 --high_pass 1
            --frames_per_side 60)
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
echo
echo "demo: report: $WS/report.html"
echo "demo: measurements: $WS/measurements.csv"
echo "demo: finished in $(( $(date +%s) - t0 )) s"
