#!/usr/bin/env bash
# Benchmark of the single-side metric reconstruction (issue: single side).
#
#   scripts/bench_single_side.sh [OUT_DIR] [PRESETS] [SEED]
#   defaults: OUT_DIR=bench/single_side_work  PRESETS="default row30"  SEED=1
#   REUSE_SFM=1: a side whose OUT_DIR/ws/PRESET-sSEED/SIDE/sparse/0 exists
#   (with its timings.txt) keeps that stock SfM; only depth_ba runs again.
#   SIDES="front" (default "front back"): the sides to run (a 600-frame
#   row30 side takes over an hour of SfM on 2 cores).
#
# For each preset: synthesise a row, reconstruct both sides with
# scripts/reconstruct_side.sh (stock COLMAP + treemorph depth_ba), then
# compare three variants against ground_truth.json:
#   stock_sim3    stock COLMAP, best similarity to the truth (upper bound of SfM)
#   median_scale  stock COLMAP scaled by the median depth ratio only (SE(3))
#   depth_ba      treemorph depth-aware BA, Eq. (2)                  (SE(3))
# and time treemorph's BA against stock `colmap bundle_adjuster` on the same
# model. Writes bench/single_side.md (table + command) and JSON per run.
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
OUT=$(realpath -m "${1:-$HERE/bench/single_side_work}")
PRESETS=${2:-default row30}
SEED=${3:-1}
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
export TREEMORPH GLOG_logtostderr=1
PY=/usr/bin/python3
mkdir -p "$OUT"
RESULTS=$OUT/results.jsonl
: > "$RESULTS"

now_ms() { date +%s%3N; }

for preset in $PRESETS; do
  ROW=$OUT/rows/$preset-s$SEED
  WS=$OUT/ws/$preset-s$SEED
  if [ ! -f "$ROW/ground_truth.json" ]; then
    t0=$(now_ms)
    "$TREEMORPH" synth --preset "$preset" --seed "$SEED" --output "$ROW"
    echo "synth $preset: $(( $(now_ms) - t0 )) ms"
  fi
  for side in ${SIDES:-front back}; do
    S=$WS/$side
    if [ -n "${REUSE_SFM:-}" ] && [ -f "$S/sparse/0/images.bin" ]; then
      # The stock SfM of an earlier run (its timings.txt kept): only the
      # treemorph step of reconstruct_side.sh, depth_ba -> metric/.
      echo "bench_single_side: $preset $side: reusing $S/sparse/0 (REUSE_SFM)"
      mkdir -p "$S/logs"
      t0=$(now_ms)
      "$TREEMORPH" depth_ba --row_path "$ROW" --side "$side" --input_path "$S/sparse/0" \
        --output_path "$S/metric" --report_path "$S/depth_ba_report.json" \
        --print_progress 0 > "$S/logs/depth_ba.log"
      sed -i '/^depth_ba /d' "$S/timings.txt" 2>/dev/null || true
      echo "depth_ba $(( ($(now_ms) - t0) / 1000 ))" >> "$S/timings.txt"
    else
      "$HERE/scripts/reconstruct_side.sh" "$ROW" "$side" "$WS"
    fi
    "$TREEMORPH" evaluate_trajectory --ground_truth "$ROW/ground_truth.json" \
      --input_path "$S/sparse/0" --side "$side" --alignment sim3 --output "$S/eval_stock_sim3.json"
    "$TREEMORPH" depth_ba --row_path "$ROW" --side "$side" --input_path "$S/sparse/0" \
      --output_path "$S/median_scaled" --scale_method median --skip_ba 1 \
      --report_path "$S/median_report.json" --print_progress 0 > "$S/logs/median_scale.log"
    "$TREEMORPH" evaluate_trajectory --ground_truth "$ROW/ground_truth.json" \
      --input_path "$S/median_scaled" --side "$side" --alignment se3 --output "$S/eval_median.json"
    "$TREEMORPH" evaluate_trajectory --ground_truth "$ROW/ground_truth.json" \
      --input_path "$S/metric" --side "$side" --alignment se3 --output "$S/eval_depth_ba.json"
    # Same model, same process: stock bundle_adjuster vs treemorph depth_ba.
    rm -rf "$S/stock_ba" && mkdir -p "$S/stock_ba"
    t0=$(now_ms)
    colmap bundle_adjuster --input_path "$S/sparse/0" --output_path "$S/stock_ba" \
      --BundleAdjustment.refine_focal_length 0 --BundleAdjustment.refine_principal_point 0 \
      --BundleAdjustment.refine_extra_params 0 > "$S/logs/stock_bundle_adjuster.log" 2>&1
    stock_ms=$(( $(now_ms) - t0 ))
    t0=$(now_ms)
    "$TREEMORPH" depth_ba --row_path "$ROW" --side "$side" --input_path "$S/sparse/0" \
      --output_path "$S/metric_timed" --print_progress 0 > "$S/logs/depth_ba_timed.log"
    ours_ms=$(( $(now_ms) - t0 ))
    $PY - "$preset" "$side" "$S" "$stock_ms" "$ours_ms" >> "$RESULTS" <<'PYEOF'
import json, sys, os
preset, side, s, stock_ms, ours_ms = sys.argv[1:6]
def load(n): return json.load(open(os.path.join(s, n)))
timings = {}
for line in open(os.path.join(s, "timings.txt")):
    k, v = line.split(); timings[k] = float(v)
print(json.dumps({"preset": preset, "side": side,
  "stock_sim3": load("eval_stock_sim3.json"), "median": load("eval_median.json"),
  "depth_ba": load("eval_depth_ba.json"), "report": load("depth_ba_report.json"),
  "median_report": load("median_report.json"),
  "stock_ba_s": int(stock_ms) / 1000.0, "depth_ba_s": int(ours_ms) / 1000.0,
  "stages": timings}))
PYEOF
  done
done

$PY - "$RESULTS" "$HERE/bench/single_side.md" "$*" <<'PYEOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
out = []
out.append("# Single-side metric reconstruction benchmark\n")
out.append("Command: `scripts/bench_single_side.sh %s`\n" % sys.argv[3])
out.append("ATE = RMS of camera-centre error against ground_truth.json; "
           "stock_sim3 aligned with Sim(3) (its scale error is the SfM scale "
           "vs metres, i.e. arbitrary); median_scale and depth_ba aligned "
           "with SE(3) only, so any scale error shows in the ATE.\n")
out.append("| preset | side | frames reg. | stock_sim3 ATE (cm) | median_scale ATE (cm) | median_scale scale err (%) | depth_ba ATE (cm) | depth_ba scale err (%) | RMS reproj (px) | RMS depth (IR px / mm) | depth obs used / rejected |")
out.append("|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    rep = r["report"]
    out.append("| %s | %s | %d | %.2f | %.2f | %+.3f | %.2f | %+.3f | %.3f | %.3f / %.1f | %d / %d |" % (
        r["preset"], r["side"], r["depth_ba"]["poses"],
        100 * r["stock_sim3"]["ate_rms_m"], 100 * r["median"]["ate_rms_m"],
        r["median"]["scale_error_percent"], 100 * r["depth_ba"]["ate_rms_m"],
        r["depth_ba"]["scale_error_percent"], rep["rms_reprojection_px"],
        rep["rms_depth_px"], 1000 * rep["rms_depth_m"],
        rep["num_depth_residuals"], rep["num_depth_rejected"]))
out.append("\n## Wall time (s)\n")
out.append("| preset | side | feature_extractor | vocab_tree | sequential_matcher | mapper | depth_ba (stage) | stock bundle_adjuster | treemorph depth_ba | ratio ours/stock |")
out.append("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    st = r["stages"]
    out.append("| %s | %s | %.1f | %.1f | %.1f | %.1f | %.1f | %.2f | %.2f | %.2f |" % (
        r["preset"], r["side"], st.get("feature_extractor", 0), st.get("vocab_tree_builder", 0),
        st.get("sequential_matcher", 0), st.get("mapper", 0), st.get("depth_ba", 0),
        r["stock_ba_s"], r["depth_ba_s"], r["depth_ba_s"] / max(r["stock_ba_s"], 1e-9)))
out.append("\nThe treemorph depth_ba time includes reading the row's depth frames and the metric-scale step; stock bundle_adjuster runs with intrinsics fixed on the same stock model.\n")
open(sys.argv[2], "w").write("\n".join(out) + "\n")
print("\n".join(out))
PYEOF
