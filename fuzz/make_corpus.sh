#!/usr/bin/env bash
# Regenerates the seed corpora of fuzz/corpus/<harness>/ from a synthetic row
# (`treemorph synth --preset tiny`), stock COLMAP 3.8's own outputs
# (model_converter, database_creator + feature_extractor + exhaustive_matcher)
# and hand-made seeds (fuzz/make_corpus.py). Every seed is a few KB.
#
#   fuzz/make_corpus.sh                   # needs build/treemorph
#   TREEMORPH=/path/to/treemorph fuzz/make_corpus.sh
#
# The regression inputs of the findings (fuzz/corpus/*/regress_*) are not
# touched; every other file of fuzz/corpus/ is replaced. Minutes (the synth
# row is the slow part).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
TREEMORPH=${TREEMORPH:-$ROOT/build/treemorph}
COLMAP=${COLMAP:-colmap}
PY=/usr/bin/python3
CORPUS=$ROOT/fuzz/corpus
[ -x "$TREEMORPH" ] || { echo "make_corpus: no $TREEMORPH (build it first)" >&2; exit 1; }

TMP=$(mktemp -d "${TMPDIR:-/tmp}/treemorph_corpus_XXXXXX")
trap 'rm -rf "$TMP"' EXIT

# Keep the regression inputs, drop the rest.
if [ -d "$CORPUS" ]; then
  find "$CORPUS" -type f ! -name 'regress_*' -delete
fi
mkdir -p "$CORPUS"
put() {  # put HARNESS NAME < data
  mkdir -p "$CORPUS/$1"
  cat > "$CORPUS/$1/$2"
}

# --- a synthetic row: rig.json, LabelMe, config.json, PNG crops
"$TREEMORPH" synth --preset tiny --trees 2 --output "$TMP/row" \
  --write_config "$TMP/config.json" > "$TMP/synth.log" 2>&1
put rig rig.json < "$TMP/row/rig.json"
put config config.json < "$TMP/config.json"
echo '{}' | put config empty.json
echo '{"seed": 7, "scene": {"num_trees": 3}}' | put config partial.json
n=0
for f in "$TMP"/row/front/annotations/*.json "$TMP"/row/back/annotations/*.json; do
  [ -f "$f" ] || continue
  [ "$(stat -c %s "$f")" -le 4096 ] || continue
  put labelme "synth_$(basename "$(dirname "$(dirname "$f")")")_$(basename "$f")" < "$f"
  n=$((n + 1))
  [ "$n" -ge 3 ] && break
done
$PY fuzz/make_corpus.py "$CORPUS" "$TMP/row"

# --- COLMAP models: a tiny hand-written TXT model, converted by COLMAP to
# BIN and back to TXT (so both seeds are as COLMAP writes them).
mkdir -p "$TMP/model_in" "$TMP/model_bin" "$TMP/model_txt"
cat > "$TMP/model_in/cameras.txt" <<'EOF'
# Camera list with one line of data per camera:
1 PINHOLE 320 240 216.48 216.65 160.35 118.95
2 OPENCV 320 240 210 211 160 120 0.01 -0.002 0.0001 0.0002
EOF
cat > "$TMP/model_in/images.txt" <<'EOF'
# Image list with two lines of data per image:
1 1 0 0 0 0 0 0 1 000000.png
100.5 80.25 1 200.0 120.0 -1 150 60 2
2 0.99950656036573 0 0.031410759078128 0 -0.1 0 0 1 000001.png
101.5 80.0 1 201 119 -1
3 0.70710678118654757 0 0 0.70710678118654757 0.2 0.1 0.05 2 000002.png

EOF
cat > "$TMP/model_in/points3D.txt" <<'EOF'
# 3D point list with one line of data per point:
1 0.1 0.2 3.0 200 120 40 0.35 1 0 2 0
2 -0.4 0.1 2.5 90 90 90 -1 1 2
EOF
"$COLMAP" model_converter --input_path "$TMP/model_in" \
  --output_path "$TMP/model_bin" --output_type BIN > /dev/null 2>&1
"$COLMAP" model_converter --input_path "$TMP/model_bin" \
  --output_path "$TMP/model_txt" --output_type TXT > /dev/null 2>&1
for kind in cameras images points3D; do
  lower=$(echo "$kind" | tr 'A-Z' 'a-z')
  put "${lower}_bin" "colmap_${kind}.bin" < "$TMP/model_bin/$kind.bin"
  put "${lower}_txt" "colmap_${kind}.txt" < "$TMP/model_txt/$kind.txt"
  printf '\0\0\0\0\0\0\0\0' | put "${lower}_bin" "empty_${kind}.bin"
done

# --- a COLMAP database: 2 crops of the row's frames, SIFT features and
# matches by stock COLMAP, annotations by treemorph import_annotations; then
# rewritten with 512-byte pages (small) in rollback-journal mode, plus a
# WAL-mode copy.
mkdir -p "$TMP/images"
$PY - "$TMP/row" "$TMP/images" <<'EOF'
import sys
sys.path.insert(0, "fuzz")
import make_corpus as m
row, out = sys.argv[1], sys.argv[2]
for i, name in enumerate(("000000.png", "000001.png")):
    data = m.png_crop(row + "/front/color/" + name, 80, 60, 160, 120)
    open(out + "/" + name, "wb").write(data)
EOF
DB=$TMP/database.db
"$COLMAP" database_creator --database_path "$DB" > /dev/null 2>&1
"$COLMAP" feature_extractor --database_path "$DB" --image_path "$TMP/images" \
  --ImageReader.single_camera 1 --ImageReader.camera_model PINHOLE \
  --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads 1 \
  --SiftExtraction.max_num_features 24 > /dev/null 2>&1
"$COLMAP" exhaustive_matcher --database_path "$DB" --SiftMatching.use_gpu 0 \
  --SiftMatching.num_threads 1 > /dev/null 2>&1 || true
cat > "$TMP/coco.json" <<'EOF'
{"images": [{"id": 1, "file_name": "000000.png", "width": 160, "height": 120},
            {"id": 2, "file_name": "000001.png", "width": 160, "height": 120}],
 "annotations": [
  {"id": 1, "image_id": 1, "category_id": 1, "attributes": {"tree_id": "T-01"},
   "segmentation": [[40, 10, 52, 10, 53, 100, 39, 100]]},
  {"id": 2, "image_id": 1, "category_id": 2, "attributes": {"tree_id": "T-01"},
   "segmentation": [], "bbox": [20, 100, 60, 19]},
  {"id": 3, "image_id": 2, "category_id": 1, "attributes": {"tree_id": "T-02"},
   "segmentation": [[90, 5, 101, 5, 100, 90]]}],
 "categories": [{"id": 1, "name": "trunk"}, {"id": 2, "name": "ground"}]}
EOF
"$TREEMORPH" import_annotations --database_path "$DB" \
  --annotations "$TMP/coco.json" > /dev/null
put coco colmap_db_import.json < "$TMP/coco.json"
# The stored source names the scratch file: keep no machine path in a seed.
sqlite3 "$DB" "UPDATE treemorph_annotations SET source = replace(source, '$TMP/', 'WORK/');" > /dev/null
sqlite3 "$DB" "PRAGMA journal_mode=DELETE;" > /dev/null
cp "$DB" "$TMP/small.db"
sqlite3 "$TMP/small.db" "PRAGMA page_size=512; VACUUM;" > /dev/null
put database colmap_features_annotations.db < "$TMP/small.db"
cp "$TMP/small.db" "$TMP/wal.db"
sqlite3 "$TMP/wal.db" "PRAGMA journal_mode=WAL;" > /dev/null
put database colmap_features_annotations_wal.db < "$TMP/wal.db"
"$COLMAP" database_creator --database_path "$TMP/empty.db" > /dev/null 2>&1
sqlite3 "$TMP/empty.db" "PRAGMA journal_mode=DELETE; PRAGMA page_size=512; VACUUM;" > /dev/null
put database colmap_empty.db < "$TMP/empty.db"

echo "make_corpus: $(find "$CORPUS" -type f | wc -l) files, $(du -sk "$CORPUS" | cut -f1) KB in fuzz/corpus"
find "$CORPUS" -type f -size +8k -printf 'make_corpus: large seed %p (%s bytes)\n'
