#!/usr/bin/env bash
# Single-side metric reconstruction (paper Sec. "Single-Side Reconstruction"),
# then treemorph's depth-aware bundle adjustment (Eq. (2)).
#
#   scripts/reconstruct_side.sh ROW SIDE WORKSPACE [--sfm fast|stock]
#
# Both paths start with stock COLMAP's CPU SIFT into the side's database.
#  fast (default): `treemorph rgbd_sfm` places every frame by RGB-D odometry
#    on those keypoints and the row's depth, chooses the image pairs from the
#    poses and the frames' overlap, matches them guided by the poses and
#    stores the verified matches in the database; stock `colmap
#    point_triangulator` triangulates on those poses and `colmap
#    image_registrator` registers the frames the odometry could not place;
#    after one depth_ba the points are triangulated again on its poses.
#    When the odometry places too few frames (depth missing, all zero, or of
#    a scale outside the valid range), the side falls back to the stock path
#    with a warning naming the frames.
#  stock: the all-stock reference (bench/RESULTS.md, session 12, compares
#    the two): a vocabulary tree from the side's own
#    descriptors, sequential matching with loop detection, the incremental
#    mapper (largest model kept, unregistered frames retried with
#    image_registrator).
#
# Leaves WORKSPACE/SIDE/database.db, WORKSPACE/SIDE/sparse/0 (COLMAP's model
# before the metric refinement), WORKSPACE/SIDE/metric/ (metres, after
# depth-aware BA), WORKSPACE/SIDE/sfm_report.json (fast path: which frames
# took which path) and a log per stage in WORKSPACE/SIDE/logs/.
# Environment: TREEMORPH (binary, default build/treemorph), COLMAP (binary),
# SFM (fast or stock, overridden by --sfm), FAST_ROUNDS (fast path: 1 or 2
# rounds of triangulation + depth_ba, default 2), NUM_THREADS, SIFT_MAX_FEATURES,
# SEQ_OVERLAP, VOCAB_WORDS, VOCAB_MAX_IMAGES (images whose descriptors train
# the vocabulary tree; -1 = all), RGBD_SFM_ARGS, DEPTH_BA_ARGS,
# TREEMORPH_PROGRESS=1 (also print COLMAP's "[k/N]" progress lines, for
# scripts/run_row.sh).
set -euo pipefail

SFM=${SFM:-fast}
FAST_ROUNDS=${FAST_ROUNDS:-2}
if [ $# -eq 5 ] && [ "$4" = "--sfm" ]; then
  SFM=$5
elif [ $# -ne 3 ]; then
  echo "usage: $0 ROW SIDE WORKSPACE [--sfm fast|stock]" >&2
  exit 2
fi
case "$SFM" in fast|stock) ;; *) echo "error: --sfm must be fast or stock, got '$SFM'" >&2; exit 2;; esac
ROW=$(realpath "$1")
SIDE=$2
WS=$(realpath -m "$3")
HERE=$(cd "$(dirname "$0")/.." && pwd)
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
COLMAP=${COLMAP:-colmap}
NUM_THREADS=${NUM_THREADS:-$(nproc)}
SIFT_MAX_FEATURES=${SIFT_MAX_FEATURES:-4096}
SEQ_OVERLAP=${SEQ_OVERLAP:-10}
VOCAB_WORDS=${VOCAB_WORDS:-512}
VOCAB_BRANCHING=${VOCAB_BRANCHING:-8}
VOCAB_MAX_IMAGES=${VOCAB_MAX_IMAGES:-100}
TREEMORPH_PROGRESS=${TREEMORPH_PROGRESS:-0}
export GLOG_logtostderr=1

case "$SIDE" in front|back) ;; *) echo "error: SIDE must be front or back, got '$SIDE'" >&2; exit 2;; esac
[ -x "$TREEMORPH" ] || { echo "error: $TREEMORPH: treemorph binary not found (build first, or set TREEMORPH)" >&2; exit 1; }
command -v "$COLMAP" >/dev/null || { echo "error: colmap not found (scripts/install_deps.sh)" >&2; exit 1; }
IMAGES=$ROW/$SIDE/color
[ -d "$IMAGES" ] || { echo "error: $IMAGES: no such folder" >&2; exit 1; }
"$TREEMORPH" validate_row --row_path "$ROW" >/dev/null

OUT=$WS/$SIDE
LOGS=$OUT/logs
mkdir -p "$LOGS"
DB=$OUT/database.db

stage_failed() {  # stage_failed NAME
  local log=$LOGS/$1.log
  echo "error: stage $1 failed; it said:" >&2
  grep -E "ERROR|Error|error|Check failed|what\(\)" "$log" | tail -n 5 >&2 || tail -n 5 "$log" >&2
  echo "(full log: $log)" >&2
  exit 1
}

# The bookkeeping both stage runners share: the log's first line, the "..."
# line, and at the end the "done in" line and WS/SIDE/timings.txt.
stage_begin() {  # stage_begin NAME COMMAND...
  local name=$1; shift
  echo "[$SIDE] $name: $*" > "$LOGS/$name.log"
  echo "[$SIDE] $name ..."
}
stage_end() {  # stage_end NAME T0_MS [SUFFIX]
  local ms=$(( $(date +%s%3N) - $2 ))
  printf "[%s] %s done in %d.%03d s%s\n" "$SIDE" "$1" $((ms / 1000)) $((ms % 1000)) "${3:-}"
  printf "%s %d.%03d\n" "$1" $((ms / 1000)) $((ms % 1000)) >> "$OUT/timings.txt"
}

# stage_rc VAR NAME command...: like stage, but stores the exit code in VAR
# instead of failing.
stage_rc() {
  local var=$1 name=$2; shift 2
  local t0; t0=$(date +%s%3N)
  stage_begin "$name" "$@"
  local code=0
  "$@" >> "$LOGS/$name.log" 2>&1 || code=$?
  printf -v "$var" '%s' "$code"
  stage_end "$name" "$t0" " (exit $code)"
  grep -E "^rgbd_sfm: " "$LOGS/$name.log" | sed "s/^/  [$SIDE] /" || true
}

stage() {  # stage NAME command...
  local name=$1; shift
  local log=$LOGS/$name.log
  local t0; t0=$(date +%s%3N)
  stage_begin "$name" "$@"
  local ok=1
  if [ "$TREEMORPH_PROGRESS" = 1 ]; then
    "$@" 2>&1 | tee -a "$log" | { grep --line-buffered -E '\[[0-9]+/[0-9]+\]' | sed -u "s/^/  [$SIDE] $name: /" || true; } || ok=0
  else
    "$@" >> "$log" 2>&1 || ok=0
  fi
  if [ $ok = 0 ]; then
    stage_failed "$name"
  fi
  stage_end "$name" "$t0"
}

rm -f "$OUT/timings.txt"
MODEL=$("$TREEMORPH" rig_info --rig_path "$ROW/rig.json" --print colmap_model)
PARAMS=$("$TREEMORPH" rig_info --rig_path "$ROW/rig.json" --print colmap_params)
rm -f "$DB" "$DB-wal" "$DB-shm"

stage feature_extractor "$COLMAP" feature_extractor --database_path "$DB" \
  --image_path "$IMAGES" --ImageReader.camera_model "$MODEL" \
  --ImageReader.single_camera 1 --ImageReader.camera_params "$PARAMS" \
  --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$NUM_THREADS" \
  --SiftExtraction.max_num_features "$SIFT_MAX_FEATURES"

stock_sfm() {
  # Vocabulary tree from this side's own descriptors (none can be downloaded):
  # num_visual_words may not exceed the number of descriptors. 512 words with
  # branching 8 (three levels) train in seconds; COLMAP 3.8's builder took
  # 10x-15x the CPU time for 1024 words (measured on a 36-frame side: 3 s vs
  # 34-48 s of CPU), and retrieval within one side of a few hundred frames
  # does not need more words.
  NUM_DESC=$(sqlite3 "$DB" "SELECT COALESCE(SUM(rows),0) FROM descriptors;")
  WORDS=$VOCAB_WORDS
  if [ "$NUM_DESC" -lt "$WORDS" ]; then WORDS=$NUM_DESC; fi
  BRANCH=$VOCAB_BRANCHING
  if [ "$WORDS" -lt "$BRANCH" ]; then BRANCH=$WORDS; fi
  # COLMAP refuses --max_num_images above the number of images.
  NUM_IMAGES=$(sqlite3 "$DB" "SELECT COUNT(*) FROM images;")
  VT_IMAGES=$VOCAB_MAX_IMAGES
  if [ "$VT_IMAGES" -lt 0 ] || [ "$VT_IMAGES" -gt "$NUM_IMAGES" ]; then VT_IMAGES=$NUM_IMAGES; fi
  LOOP_ARGS=(--SequentialMatching.loop_detection 0)
  if [ "$WORDS" -ge 64 ]; then
    stage vocab_tree_builder "$COLMAP" vocab_tree_builder --database_path "$DB" \
      --vocab_tree_path "$OUT/vocab_tree.bin" --num_visual_words "$WORDS" \
      --branching "$BRANCH" --num_iterations 5 --max_num_images "$VT_IMAGES"
    LOOP_ARGS=(--SequentialMatching.loop_detection 1
               --SequentialMatching.vocab_tree_path "$OUT/vocab_tree.bin")
  else
    echo "[$SIDE] only $NUM_DESC descriptors: loop detection off"
  fi

  stage sequential_matcher "$COLMAP" sequential_matcher --database_path "$DB" \
    --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$NUM_THREADS" \
    --SequentialMatching.overlap "$SEQ_OVERLAP" "${LOOP_ARGS[@]}"

  rm -rf "$OUT/sparse_all" && mkdir -p "$OUT/sparse_all"
  stage mapper "$COLMAP" mapper --database_path "$DB" --image_path "$IMAGES" \
    --output_path "$OUT/sparse_all" --Mapper.num_threads "$NUM_THREADS" \
    --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
    --Mapper.ba_refine_extra_params 0

  # The largest model (the mapper numbers models in the order they finish).
  BEST=""; BEST_N=-1
  for m in "$OUT"/sparse_all/*/; do
    [ -f "$m/images.bin" ] || continue
    n=$("$TREEMORPH" model_info --input_path "$m" | awk -F': ' '/^Registered images/ {print $2}')
    if [ "${n:-0}" -gt "$BEST_N" ]; then BEST_N=$n; BEST=$m; fi
  done
  if [ -z "$BEST" ]; then
    echo "error: stage mapper: COLMAP registered no images of $IMAGES (see $LOGS/mapper.log)" >&2
    exit 1
  fi
  NUM_MODELS=$(find "$OUT/sparse_all" -mindepth 1 -maxdepth 1 -type d | wc -l)
  TOTAL=$(find "$IMAGES" -maxdepth 1 -type f \( -name '*.png' -o -name '*.jpg' -o -name '*.jpeg' \) | wc -l)
  rm -rf "$OUT/sparse" && mkdir -p "$OUT/sparse" && cp -r "$BEST" "$OUT/sparse/0"

  if [ "$BEST_N" -lt "$TOTAL" ]; then
    echo "[$SIDE] $((TOTAL - BEST_N)) of $TOTAL frames unregistered in the largest of $NUM_MODELS models: trying image_registrator"
    mkdir -p "$OUT/sparse_reg"
    stage image_registrator "$COLMAP" image_registrator --database_path "$DB" \
      --input_path "$OUT/sparse/0" --output_path "$OUT/sparse_reg" \
      --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
      --Mapper.ba_refine_extra_params 0
    n=$("$TREEMORPH" model_info --input_path "$OUT/sparse_reg" | awk -F': ' '/^Registered images/ {print $2}')
    if [ "${n:-0}" -gt "$BEST_N" ]; then
      rm -rf "$OUT/sparse/0" && mv "$OUT/sparse_reg" "$OUT/sparse/0"; BEST_N=$n
    else
      rm -rf "$OUT/sparse_reg"
    fi
  fi
}

# The fast path; sets FAST_FALLBACK=1 (nothing written to the model folders
# or the database) when the odometry placed too few frames, so that the
# caller falls back. (Not called as a condition: set -e stays in force.)
fast_sfm() {
  local rc=0
  rm -rf "$OUT/odometry" "$OUT/sfm_report.json"
  mkdir -p "$OUT/odometry"
  # shellcheck disable=SC2086
  stage_rc rc rgbd_sfm "$TREEMORPH" rgbd_sfm --row_path "$ROW" --side "$SIDE" \
    --database_path "$DB" --output_path "$OUT/odometry" \
    --report_path "$OUT/sfm_report.json" --num_threads "$NUM_THREADS" ${RGBD_SFM_ARGS:-}
  if [ "$rc" = 3 ]; then
    local list
    list=$(grep -E "warning: the odometry" "$LOGS/rgbd_sfm.log" | sed 's/^rgbd_sfm: //' || true)
    echo "[$SIDE] warning: the fast path cannot reconstruct this side: $(grep -E '^error:' "$LOGS/rgbd_sfm.log" | tail -n 1)" >&2
    [ -n "$list" ] && echo "[$SIDE] $list" >&2
    echo "[$SIDE] falling back to the stock path (sequential matching + mapper)" >&2
    FAST_FALLBACK=1
    return 0
  elif [ "$rc" != 0 ]; then
    stage_failed rgbd_sfm
  fi
  rm -rf "$OUT/sparse" && mkdir -p "$OUT/sparse/0"
  stage point_triangulator "$COLMAP" point_triangulator --database_path "$DB" \
    --image_path "$IMAGES" --input_path "$OUT/odometry" \
    --output_path "$OUT/sparse/0" --Mapper.num_threads "$NUM_THREADS" \
    --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
    --Mapper.ba_refine_extra_params 0
  TOTAL=$(find "$IMAGES" -maxdepth 1 -type f \( -name '*.png' -o -name '*.jpg' -o -name '*.jpeg' \) | wc -l)
  BEST_N=$("$TREEMORPH" model_info --input_path "$OUT/sparse/0" | awk -F': ' '/^Registered images/ {print $2}')
  NUM_MODELS=1
  if [ "${BEST_N:-0}" -lt "$TOTAL" ]; then
    echo "[$SIDE] $((TOTAL - BEST_N)) of $TOTAL frames not placed by the odometry: trying image_registrator"
    rm -rf "$OUT/sparse_reg" && mkdir -p "$OUT/sparse_reg"
    stage image_registrator "$COLMAP" image_registrator --database_path "$DB" \
      --input_path "$OUT/sparse/0" --output_path "$OUT/sparse_reg" \
      --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
      --Mapper.ba_refine_extra_params 0
    local n
    n=$("$TREEMORPH" model_info --input_path "$OUT/sparse_reg" | awk -F': ' '/^Registered images/ {print $2}')
    if [ "${n:-0}" -gt "$BEST_N" ]; then
      rm -rf "$OUT/sparse/0" && mv "$OUT/sparse_reg" "$OUT/sparse/0"; BEST_N=$n
    else
      rm -rf "$OUT/sparse_reg"
    fi
  fi
  # Second round: the odometry's drift splits tracks that point_triangulator
  # (poses fixed) cannot merge; after one depth-aware BA the poses agree
  # better, and triangulating again from the database's matches on them
  # joins those tracks (default-s1 back: ATE 5.05 -> 4.54 mm). The final
  # depth_ba below refines that model.
  if [ "$FAST_ROUNDS" -ge 2 ]; then
    # shellcheck disable=SC2086
    stage depth_ba_round1 "$TREEMORPH" depth_ba --row_path "$ROW" --side "$SIDE" \
      --input_path "$OUT/sparse/0" --output_path "$OUT/metric_round1" \
      --num_threads "$NUM_THREADS" ${DEPTH_BA_ARGS:-}
    rm -rf "$OUT/sparse/0" && mkdir -p "$OUT/sparse/0"
    stage point_triangulator_round2 "$COLMAP" point_triangulator --database_path "$DB" \
      --image_path "$IMAGES" --input_path "$OUT/metric_round1" \
      --output_path "$OUT/sparse/0" --clear_points 1 --Mapper.num_threads "$NUM_THREADS" \
      --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
      --Mapper.ba_refine_extra_params 0
    rm -rf "$OUT/metric_round1"
  fi
  return 0
}

if [ "$SFM" = fast ]; then
  # rgbd_sfm writes nothing into the database when it gives up.
  FAST_FALLBACK=0
  fast_sfm
  if [ "$FAST_FALLBACK" = 1 ]; then SFM=stock; fi
fi
SFM_REPORT_ARGS=()
if [ "$SFM" = stock ]; then
  rm -f "$OUT/sfm_report.json"
  stock_sfm
else
  SFM_REPORT_ARGS=(--sfm_report_path "$OUT/sfm_report.json")
fi
if [ "$SFM" = fast ]; then
  echo "[$SIDE] registered $BEST_N of $TOTAL frames (fast path: odometry poses, point_triangulator)"
else
  echo "[$SIDE] registered $BEST_N of $TOTAL frames ($NUM_MODELS model(s) from the mapper)"
fi
if [ "$BEST_N" -lt 3 ]; then
  echo "error: stage mapper: only $BEST_N frames of $IMAGES registered; at least 3 are needed" >&2
  exit 1
fi

# shellcheck disable=SC2086
stage depth_ba "$TREEMORPH" depth_ba --row_path "$ROW" --side "$SIDE" \
  --input_path "$OUT/sparse/0" --output_path "$OUT/metric" \
  --report_path "$OUT/depth_ba_report.json" --num_threads "$NUM_THREADS" \
  --sfm "$SFM" ${SFM_REPORT_ARGS[@]+"${SFM_REPORT_ARGS[@]}"} ${DEPTH_BA_ARGS:-}
tail -n 12 "$LOGS/depth_ba.log"
echo "[$SIDE] wrote $OUT/sparse/0 ($SFM SfM) and $OUT/metric (metric)"
