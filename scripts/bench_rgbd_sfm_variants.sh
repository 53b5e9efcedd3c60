#!/usr/bin/env bash
# Re-runs the fast SfM path of one side from its features with other
# rgbd_sfm options, for choosing them (bench/RESULTS.md, session 12):
# rgbd_sfm, point_triangulator, depth_ba, a second triangulation + depth_ba
# (FAST_ROUNDS=2), then the camera ATE against ground_truth.json.
#
#   scripts/bench_rgbd_sfm_variants.sh ROW SIDE DATABASE WORK NAME [RGBD_SFM_ARGS...]
#
# DATABASE is a side's database with SIFT features (WS/SIDE/database.db of a
# reconstruct_side.sh run); it is copied, never changed. Prints one line:
# NAME: odometry ATE, final ATE / scale error, RMS reprojection, points, s.
set -euo pipefail
if [ $# -lt 5 ]; then
  echo "usage: $0 ROW SIDE DATABASE WORK NAME [RGBD_SFM_ARGS...]" >&2
  exit 2
fi
HERE=$(cd "$(dirname "$0")/.." && pwd)
ROW=$(realpath "$1"); SIDE=$2; SRC=$(realpath "$3"); WORK=$(realpath -m "$4"); NAME=$5
shift 5
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
COLMAP=${COLMAP:-colmap}
FAST_ROUNDS=${FAST_ROUNDS:-2}
export GLOG_logtostderr=1
V=$WORK/$NAME
rm -rf "$V" && mkdir -p "$V/odometry" "$V/sparse" "$V/metric"
cp "$SRC" "$V/database.db"
sqlite3 "$V/database.db" "DELETE FROM matches; DELETE FROM two_view_geometries;"
t0=$(date +%s.%N)
"$TREEMORPH" rgbd_sfm --row_path "$ROW" --side "$SIDE" --database_path "$V/database.db" \
  --output_path "$V/odometry" --report_path "$V/sfm_report.json" "$@" > "$V/rgbd_sfm.log" 2>&1
triangulate() {  # triangulate INPUT OUTPUT [extra...]
  local in=$1 out=$2; shift 2
  rm -rf "$out" && mkdir -p "$out"
  "$COLMAP" point_triangulator --database_path "$V/database.db" \
    --image_path "$ROW/$SIDE/color" --input_path "$in" --output_path "$out" \
    --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
    --Mapper.ba_refine_extra_params 0 "$@" >> "$V/triangulator.log" 2>&1
}
triangulate "$V/odometry" "$V/sparse"
if [ "$FAST_ROUNDS" -ge 2 ]; then
  "$TREEMORPH" depth_ba --row_path "$ROW" --side "$SIDE" --input_path "$V/sparse" \
    --output_path "$V/metric_round1" > "$V/depth_ba_round1.log" 2>&1
  triangulate "$V/metric_round1" "$V/sparse" --clear_points 1
fi
"$TREEMORPH" depth_ba --row_path "$ROW" --side "$SIDE" --input_path "$V/sparse" \
  --output_path "$V/metric" --report_path "$V/depth_ba_report.json" > "$V/depth_ba.log" 2>&1
t1=$(date +%s.%N)
ate() {  # ate MODEL -> "rms_mm scale_percent"
  "$TREEMORPH" evaluate_trajectory --ground_truth "$ROW/ground_truth.json" --side "$SIDE" \
    --input_path "$1" --output "$V/ate.json" > /dev/null
  /usr/bin/python3 -c "import json; j = json.load(open('$V/ate.json')); print('%.2f %+.3f' % (1000 * j['ate_rms_m'], j['scale_error_percent']))"
}
read -r odo_ate _ <<< "$(ate "$V/odometry")"
read -r ate_mm scale <<< "$(ate "$V/metric")"
/usr/bin/python3 - "$NAME" "$odo_ate" "$ate_mm" "$scale" "$V/depth_ba_report.json" "$t0" "$t1" <<'EOF'
import json, sys
name, odo, ate, scale, rep, t0, t1 = sys.argv[1:]
r = json.load(open(rep))
print(f"{name}: odometry ATE {odo} mm | ATE {ate} mm, scale error {scale} % | "
      f"RMS reprojection {r['rms_reprojection_px']:.3f} px | {r['num_points']} points | "
      f"{float(t1) - float(t0):.0f} s")
EOF
