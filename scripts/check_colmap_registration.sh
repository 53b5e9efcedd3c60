#!/bin/sh
# Stock COLMAP 3.8 registration check of a row dataset, one side at a time:
# CPU SIFT with the rig's intrinsics (PINHOLE, single camera), a vocabulary
# tree built from the images themselves, sequential matching with loop
# detection, the mapper with fixed intrinsics. Prints registered/total and
# the number of models per side.
#
#   scripts/check_colmap_registration.sh ROW [WORK_DIR] [SIDES]
#
# SIFT_MAX_FEATURES (default 4096, as scripts/reconstruct_side.sh).
# ROW: a row dataset (rig.json, front/, back/); WORK_DIR (default
# ROW.colmap) receives the databases and sparse models; SIDES defaults to
# "front back".
set -eu
ROW=$1
WORK=${2:-$ROW.colmap}
SIDES=${3:-front back}
COLMAP=${COLMAP:-colmap}
export GLOG_logtostderr=1
mkdir -p "$WORK"
# PINHOLE params from rig.json, principal point converted to COLMAP's
# convention (+0.5 px).
PARAMS=$(/usr/bin/python3 -c "
import json,sys
r=json.load(open(sys.argv[1]))['color']
assert r['model']=='PINHOLE', r['model']
fx,fy,cx,cy=r['params']
print('%.10g,%.10g,%.10g,%.10g'%(fx,fy,cx+0.5,cy+0.5))" "$ROW/rig.json")
echo "camera params (COLMAP convention): $PARAMS"
for SIDE in $SIDES; do
  D=$WORK/$SIDE
  rm -rf "$D"
  mkdir -p "$D/sparse"
  T0=$(date +%s)
  $COLMAP feature_extractor --database_path "$D/db.db" \
    --image_path "$ROW/$SIDE/color" --ImageReader.camera_model PINHOLE \
    --ImageReader.single_camera 1 --ImageReader.camera_params "$PARAMS" \
    --SiftExtraction.use_gpu 0 \
    --SiftExtraction.max_num_features "${SIFT_MAX_FEATURES:-4096}" > "$D/extract.log" 2>&1
  N_IMG=$(ls "$ROW/$SIDE/color" | wc -l)
  VT_IMG=$(( N_IMG < 100 ? N_IMG : 100 ))
  $COLMAP vocab_tree_builder --database_path "$D/db.db" \
    --vocab_tree_path "$D/vt.bin" --num_visual_words 512 --branching 8 \
    --num_iterations 5 --max_num_images "$VT_IMG" > "$D/vocab.log" 2>&1
  $COLMAP sequential_matcher --database_path "$D/db.db" \
    --SiftMatching.use_gpu 0 --SequentialMatching.overlap 10 \
    --SequentialMatching.loop_detection 1 \
    --SequentialMatching.vocab_tree_path "$D/vt.bin" > "$D/match.log" 2>&1
  $COLMAP mapper --database_path "$D/db.db" --image_path "$ROW/$SIDE/color" \
    --output_path "$D/sparse" --Mapper.ba_refine_focal_length 0 \
    --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0 \
    > "$D/mapper.log" 2>&1
  T1=$(date +%s)
  TOTAL=$(ls "$ROW/$SIDE/color" | wc -l)
  MODELS=0
  BEST=0
  for M in "$D"/sparse/*; do
    [ -d "$M" ] || continue
    MODELS=$((MODELS + 1))
    $COLMAP model_converter --input_path "$M" --output_path "$M" \
      --output_type TXT > /dev/null 2>&1
    N=$(grep -v '^#' "$M/images.txt" | awk 'NR%2==1' | wc -l)
    echo "$SIDE model $(basename "$M"): $N images"
    [ "$N" -gt "$BEST" ] && BEST=$N
  done
  echo "$SIDE: registered $BEST/$TOTAL in the largest of $MODELS model(s), $((T1 - T0)) s"
done
