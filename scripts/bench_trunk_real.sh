#!/usr/bin/env bash
# Real-data trunk benchmarks of the cylinder fit (paper Sec. "Trunk
# Cylinder", Eq. (4)):
#  1. per-frame trunk diameters on the orchard trunk frame set (row 96):
#     full fit (depth + 2D constraints), depth only, plain width x depth;
#  2. LiDAR trunk slices (Treescope DBH) with the same RANSAC + Ceres code.
#
#   scripts/bench_trunk_real.sh [OUT_DIR]
#
# Environment: TREEMORPH (binary, default build/treemorph), REAL (folder
# holding orchard-trunks-row96/ and treescope-dbh-train/, default
# ../shared/data/real beside the checkout). Writes OUT_DIR/trunk_frames.csv,
# OUT_DIR/trunk_frames_depth_only.csv, OUT_DIR/trunk_slices.json and the logs.
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
REAL=${REAL:-$HERE/../shared/data/real}
OUT=${1:-$HERE/build/bench_trunk_real}
mkdir -p "$OUT"

echo "== trunk frames: $REAL/orchard-trunks-row96"
"$TREEMORPH" measure_trunk_frames --frames "$REAL/orchard-trunks-row96" \
  --output "$OUT/trunk_frames.csv" --verbose 1 | tee "$OUT/trunk_frames.log"
"$TREEMORPH" measure_trunk_frames --frames "$REAL/orchard-trunks-row96" \
  --output "$OUT/trunk_frames_depth_only.csv" --no_edges 1 \
  > "$OUT/trunk_frames_depth_only.log"

# Forest trunks (DBH 25-45 cm) scanned by a LiDAR: radius limits for that
# data (10-40 cm), and an inlier band matching its shell of several
# centimetres (README); the orchard defaults are not changed.
echo "== LiDAR slices: $REAL/treescope-dbh-train"
"$TREEMORPH" fit_trunk_slice --dir "$REAL/treescope-dbh-train" \
  --min_radius_m 0.10 --max_radius_m 0.40 --inlier_threshold_m 0.03 \
  --loss_scale_m 0.01 --normal_radius_m 0.05 \
  --output "$OUT/trunk_slices.json" | tee "$OUT/trunk_slices.log"
