#!/usr/bin/env bash
# The morphology stages on the GROUND-TRUTH camera poses of a synthetic row:
# the error floor of refine_depth -> extract_semantics -> fuse_cloud ->
# build_trees (Eq. (8)) -> measure_trees, without the errors of SfM, depth BA,
# the initial transformation and the semantic BA.
#
#   scripts/bench_gt_poses.sh ROW WORKSPACE [measure_trees flags...]
#
# ROW is a synthetic row (with ground_truth.json), e.g. one that
# scripts/benchmark.sh made. Each side's model is `treemorph gt_model` (the
# true poses, in the row's world frame); the two sides are then already in
# one frame, so the merged model is written by `treemorph semantic_ba` with
# the identity as initial transformation and no iteration (it only joins
# the two sides and their semantics). Stages whose output exists are kept
# (delete WORKSPACE/<side>/depth_refined etc. to redo them); fuse_cloud and
# what follows always run. Writes WORKSPACE/evaluation.json and prints its
# summary. TREEMORPH (default build/treemorph), THREADS (default 2).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
THREADS=${THREADS:-2}
export GLOG_logtostderr=1
if [[ $# -lt 2 ]]; then
  sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
ROW=$(realpath -m "$1")
WS=$(realpath -m "$2")
shift 2
if [[ ! -f "$ROW/ground_truth.json" ]]; then
  echo "bench_gt_poses: $ROW/ground_truth.json: not found (a synthetic row is needed)" >&2
  exit 2
fi
mkdir -p "$WS/logs"
run() {  # name command...
  local name=$1
  shift
  if ! "$@" > "$WS/logs/$name.log" 2>&1; then
    echo "bench_gt_poses: stage $name failed; see $WS/logs/$name.log:" >&2
    tail -n 5 "$WS/logs/$name.log" >&2
    exit 1
  fi
}
for side in front back; do
  s=$WS/$side
  mkdir -p "$s"
  [[ -f $s/metric/images.bin ]] ||
    run "gt_model_$side" "$TREEMORPH" gt_model --row_path "$ROW" --side "$side" \
      --output "$s/metric"
  [[ -d $s/depth_refined ]] ||
    run "refine_depth_$side" "$TREEMORPH" refine_depth --row_path "$ROW" \
      --side "$side" --input_path "$s/metric" --output_path "$s/depth_refined" \
      --frames annotated --num_threads "$THREADS"
  [[ -f $s/semantics.json ]] ||
    run "semantics_$side" "$TREEMORPH" extract_semantics --row_path "$ROW" \
      --side "$side" --input_path "$s/metric" --depth_path "$s/depth_refined" \
      --output "$s/semantics.json" --report_path "$s/semantics_report.json" \
      --measurement_height_m 0.3 --num_threads "$THREADS"
done
cat > "$WS/initial_transform.json" <<'EOF'
{"status": "ok", "message": "ground-truth poses: both sides in the world frame",
 "front_from_back": {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                     "translation": [0, 0, 0]},
 "residuals": []}
EOF
run merge "$TREEMORPH" semantic_ba --row_path "$ROW" --workspace "$WS" \
  --max_num_iterations 0 --num_threads "$THREADS"
run fuse_cloud "$TREEMORPH" fuse_cloud --row_path "$ROW" --workspace "$WS" \
  --output "$WS/fused_cloud.ply" --voxel_m 0.02 --depth_subdir depth_refined
run build_trees "$TREEMORPH" build_trees --row_path "$ROW" --workspace "$WS" \
  --output "$WS/trees.json" --measurement_height_m 0.3 \
  --depth_subdir depth_refined
run measure_trees "$TREEMORPH" measure_trees --trees_path "$WS/trees.json" \
  --points_path "$WS/fused_cloud.ply" --model_path "$WS/merged" \
  --output_path "$WS" --alpha_radius_m 0.8 "$@"
run evaluate "$TREEMORPH" evaluate_measurements \
  --measurements "$WS/measurements.csv" \
  --ground_truth "$ROW/ground_truth.json" --output "$WS/evaluation.json"
grep -E "^ +(trunk_diameter|tree_height|canopy_volume)" "$WS/logs/evaluate.log"
