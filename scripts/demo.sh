#!/usr/bin/env bash
# The main job on a built-in synthetic row, from a fresh clone:
# installs the dependencies (Debian packages), builds, synthesises the
# `default` row (8 apple trees, both sides, with exact ground truth), runs
# scripts/run_row.sh on it and prints the per-tree table beside the ground
# truth and the path of report.html.
#   scripts/demo.sh [DEMO_DIR]        (default: ./demo)
# Environment: PRESET (default `default`), SEED (1), BUILD_DIR, JOBS.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
DEMO=$(realpath -m "${1:-$ROOT/demo}")
PRESET=${PRESET:-default}
SEED=${SEED:-1}
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
export BUILD_DIR
t0=$(date +%s)

scripts/build.sh
TREEMORPH=$BUILD_DIR/treemorph
export TREEMORPH

ROW=$DEMO/row-$PRESET-s$SEED
WS=$DEMO/workspace-$PRESET-s$SEED
if [ ! -f "$ROW/ground_truth.json" ]; then
  echo "demo: synthesising the $PRESET row (seed $SEED) into $ROW"
  "$TREEMORPH" synth --preset "$PRESET" --seed "$SEED" --output "$ROW"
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
