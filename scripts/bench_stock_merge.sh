#!/usr/bin/env bash
# Merge benchmark, variant (c): can stock COLMAP 3.8 merge the two sides of
# a row by itself? (issue 6; variants a, b, d are in bench/merge.md)
#
#   scripts/bench_stock_merge.sh [WORK_DIR] [SEED]
#   defaults: WORK_DIR=/tmp/treemorph_stock_merge  SEED=1
#   env: TREEMORPH (default build/treemorph), COLMAP (default colmap),
#        KINDS (default "easy_ci easy hard"), EASY_CI_FLAGS, EASY_FLAGS,
#        HARD_FLAGS (synth flags of each kind)
#
# For each row kind a small row is rendered with `treemorph synth` and given
# to stock COLMAP (CPU SIFT, single PINHOLE camera with the rig's
# intrinsics, fixed intrinsics in the mapper, one thread everywhere):
#   c1 joint   all frames of both sides in one database (images/front/*.png,
#              images/back/*.png), exhaustive matching (every cross-side pair
#              is tried), one mapper run.
#   c2 merger  the same database (same features and matches), the mapper run
#              once per side (--image_list_path = that side's frames), then
#              `colmap model_merger` of the largest front and back models.
# Evaluation against ground_truth.json (camera centres):
#   ATE        `treemorph evaluate_trajectory --alignment sim3 --side auto`
#              of the model holding both sides (one Sim(3) for all cameras);
#   cross-side the Sim(3) fitted on ONE side's cameras only (rotation from
#              the camera orientations, scale and translation from the
#              centres: one side's centres are nearly collinear, so a
#              centres-only fit leaves the roll about the row free), applied
#              to the model, RMS of the OTHER side's centres: a wrong
#              relative placement of the two sides shows up here.
# Writes WORK_DIR/results.jsonl and WORK_DIR/stock_merge.md (table).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
WORK=$(realpath -m "${1:-/tmp/treemorph_stock_merge}")
SEED=${2:-1}
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
COLMAP=${COLMAP:-colmap}
KINDS=${KINDS:-easy_ci easy hard}
# EASY_CI: the CI row as it is (4 trees, 320x240, 36 frames per side, tilted
# view, same light on both sides): too few pixels on what both sides see,
# it does not merge (bench/stock_merge.md). EASY: the same row at 640x480,
# 20 frames per side (the frame count keeps exhaustive matching of 40
# images at about 5 min on one shared core). HARD: EASY with every hard
# condition of issue 6 at once: other light on the back side (low evening
# sun from the other quadrant, warm sky), 6 trees of which 1 at each end
# lies outside the region of interest, 3x stronger wind, 0.5 m weeds
# hiding the ground.
EASY_CI_FLAGS=${EASY_CI_FLAGS:---preset tiny}
EASY_FLAGS=${EASY_FLAGS:---preset tiny --width 640 --height 480 --frames_per_side 20}
HARD_FLAGS=${HARD_FLAGS:---preset tiny --width 640 --height 480 --frames_per_side 20 \
--trees 6 --roi_hidden_trees 1 \
--back_sun_azimuth_deg 300 --back_sun_elevation_deg 20 --back_sky_hue_shift -0.7 \
--wind_leaf_amplitude_m 0.02 --weed_height_m 0.5 --weed_density_per_m2 600 \
--row_strip_weed_factor 1}
PY=/usr/bin/python3
export GLOG_logtostderr=1
mkdir -p "$WORK"
RESULTS=$WORK/results.jsonl
: > "$RESULTS"
MAPPER_OPTS=(--Mapper.num_threads 1 --Mapper.ba_refine_focal_length 0
  --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0)

now_ms() { date +%s%3N; }
log() { echo "[$(date +%H:%M:%S)] $*"; }

# Python helper: summary of a sparse folder (models, frames per side) and,
# for the largest model holding both sides, the cross-side ATE.
EVAL_PY=$WORK/eval_stock_merge.py
cat > "$EVAL_PY" <<'PYEOF'
import json, os, subprocess, sys
import numpy as np

def qvec2rot(q):
    w, x, y, z = q
    return np.array([
        [1 - 2*y*y - 2*z*z, 2*x*y - 2*w*z, 2*x*z + 2*w*y],
        [2*x*y + 2*w*z, 1 - 2*x*x - 2*z*z, 2*y*z - 2*w*x],
        [2*x*z - 2*w*y, 2*y*z + 2*w*x, 1 - 2*x*x - 2*y*y]])

def read_images(model, colmap):
    """name -> (R world_from_camera, centre) of a COLMAP model (bin or txt)."""
    txt = model
    if not os.path.exists(os.path.join(model, "images.txt")):
        txt = model.rstrip("/") + ".txt"
        os.makedirs(txt, exist_ok=True)
        subprocess.run([colmap, "model_converter", "--input_path", model,
                        "--output_path", txt, "--output_type", "TXT"],
                       check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
    out = {}
    lines = [l for l in open(os.path.join(txt, "images.txt"))
             if not l.startswith("#")]
    for l in lines[0::2]:
        f = l.split()
        if len(f) < 10:
            continue
        R_cw = qvec2rot([float(v) for v in f[1:5]])
        t_cw = np.array([float(v) for v in f[5:8]])
        out[f[9]] = (R_cw.T, -R_cw.T @ t_cw)
    return out

def side_of(name):
    return name.split("/")[0]

def fit_sim3_poses(est, ref):
    """world_gt_from_world_est: rotation = chordal mean of R_ref R_est^T,
    then least-squares scale and translation of the centres."""
    M = sum(Rr @ Re.T for (Re, _), (Rr, _) in zip(est, ref))
    U, _, Vt = np.linalg.svd(M)
    R = U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    q = np.array([c for _, c in est]); p = np.array([c for _, c in ref])
    qm, pm = q.mean(0), p.mean(0)
    rq = (q - qm) @ R.T
    s = float(np.sum(rq * (p - pm)) / np.sum(rq * rq))
    return s, R, pm - s * R @ qm

def cross_ate(images, gt, fit_side, eval_side):
    fit = [(images[n], gt[n]) for n in images if side_of(n) == fit_side and n in gt]
    ev = [(images[n], gt[n]) for n in images if side_of(n) == eval_side and n in gt]
    if len(fit) < 3 or len(ev) < 1:
        return None
    s, R, t = fit_sim3_poses([a for a, _ in fit], [b for _, b in fit])
    err = np.array([np.linalg.norm(s * R @ a[1] + t - b[1]) for a, b in ev])
    fit_err = np.array([np.linalg.norm(s * R @ a[1] + t - b[1]) for a, b in fit])
    return {"fit_side": fit_side, "eval_side": eval_side, "fit_poses": len(fit),
            "eval_poses": len(ev), "ate_rms_m": float(np.sqrt(np.mean(err**2))),
            "ate_max_m": float(err.max()),
            "fit_side_rms_m": float(np.sqrt(np.mean(fit_err**2)))}

def load_gt(path):
    g = json.load(open(path))
    out = {}
    for side, cams in g["cameras"].items():
        for c in cams:
            w = c["world_from_camera"]
            out["%s/%s.png" % (side, c["frame"])] = (
                np.array(w["rotation"]), np.array(w["translation"]))
    return out

def main():
    sparse, gt_path, colmap = sys.argv[1:4]
    gt = load_gt(gt_path)
    models = []
    if os.path.isdir(sparse):
        for m in sorted(os.listdir(sparse)):
            d = os.path.join(sparse, m)
            if m.endswith(".txt") or not os.path.isdir(d):
                continue
            if not (os.path.exists(os.path.join(d, "images.bin")) or
                    os.path.exists(os.path.join(d, "images.txt"))):
                continue
            im = read_images(d, colmap)
            models.append({"path": d, "front": sum(side_of(n) == "front" for n in im),
                           "back": sum(side_of(n) == "back" for n in im), "_im": im})
    res = {"num_models": len(models),
           "models": [{k: v for k, v in m.items() if k != "_im"} for m in models]}
    if models:
        best = max(models, key=lambda m: m["front"] + m["back"])
        res["largest"] = {k: v for k, v in best.items() if k != "_im"}
        if best["front"] >= 3 and best["back"] >= 3:
            res["cross"] = [cross_ate(best["_im"], gt, "front", "back"),
                            cross_ate(best["_im"], gt, "back", "front")]
    print(json.dumps(res))

main()
PYEOF

# Verified two-view geometries of the database, split into same-side and
# cross-side pairs.
pairs_summary() {
  $PY - "$1" <<'PYEOF'
import json, sqlite3, sys
c = sqlite3.connect(sys.argv[1]); P = 2147483647
names = dict(c.execute("select image_id, name from images"))
out = {"same": 0, "cross": 0, "cross_max_inliers": 0, "cross_tried": 0}
for pid, rows in c.execute("select pair_id, rows from two_view_geometries"):
    i2 = pid % P; i1 = (pid - i2) // P
    cross = names[i1].split("/")[0] != names[i2].split("/")[0]
    if cross: out["cross_tried"] += 1
    if rows > 0:
        out["cross" if cross else "same"] += 1
        if cross: out["cross_max_inliers"] = max(out["cross_max_inliers"], rows)
print(json.dumps(out))
PYEOF
}

for kind in $KINDS; do
  case $kind in
    easy_ci) FLAGS=$EASY_CI_FLAGS ;;
    easy) FLAGS=$EASY_FLAGS ;;
    hard) FLAGS=$HARD_FLAGS ;;
    *) FLAGS_VAR=${kind^^}_FLAGS; FLAGS=${!FLAGS_VAR} ;;  # e.g. KINDS=easy2 EASY2_FLAGS=...
  esac
  K=$WORK/$kind
  ROW=$K/row
  mkdir -p "$K/logs"
  # shellcheck disable=SC2086
  if [ ! -f "$ROW/ground_truth.json" ]; then
    log "$kind: synth $FLAGS --seed $SEED"
    t0=$(now_ms)
    "$TREEMORPH" synth $FLAGS --seed "$SEED" --threads 1 --output "$ROW" \
      --overwrite 1 > "$K/logs/synth.log" 2>&1
    echo "synth_s $(( ($(now_ms) - t0) / 1000 ))" > "$K/synth_time.txt"
  fi
  # One image folder with the two sides as sub-folders (names front/xxx.png).
  rm -rf "$K/images" "$K/db.db" "$K/joint" "$K/front" "$K/back" "$K/merged"
  mkdir -p "$K/images/front" "$K/images/back"
  for side in front back; do
    for f in "$ROW/$side/color/"*.png; do ln -s "$f" "$K/images/$side/"; done
    (cd "$K/images" && ls "$side"/*.png) > "$K/list_$side.txt"
  done
  PARAMS=$("$TREEMORPH" rig_info --rig_path "$ROW/rig.json" --print colmap_params)
  MODEL=$("$TREEMORPH" rig_info --rig_path "$ROW/rig.json" --print colmap_model)
  log "$kind: feature_extractor ($MODEL $PARAMS)"
  t0=$(now_ms)
  $COLMAP feature_extractor --database_path "$K/db.db" --image_path "$K/images" \
    --ImageReader.camera_model "$MODEL" --ImageReader.single_camera 1 \
    --ImageReader.camera_params "$PARAMS" --SiftExtraction.use_gpu 0 \
    --SiftExtraction.num_threads 1 > "$K/logs/extract.log" 2>&1
  extract_ms=$(( $(now_ms) - t0 ))
  log "$kind: exhaustive_matcher"
  t0=$(now_ms)
  $COLMAP exhaustive_matcher --database_path "$K/db.db" --SiftMatching.use_gpu 0 \
    --SiftMatching.num_threads 1 > "$K/logs/match.log" 2>&1
  match_ms=$(( $(now_ms) - t0 ))
  PAIRS=$(pairs_summary "$K/db.db")
  log "$kind: pairs $PAIRS"

  # c1: joint mapping.
  mkdir -p "$K/joint"
  log "$kind: mapper (joint)"
  t0=$(now_ms)
  $COLMAP mapper --database_path "$K/db.db" --image_path "$K/images" \
    --output_path "$K/joint" "${MAPPER_OPTS[@]}" > "$K/logs/mapper_joint.log" 2>&1 || true
  joint_ms=$(( $(now_ms) - t0 ))
  JOINT=$($PY "$EVAL_PY" "$K/joint" "$ROW/ground_truth.json" "$COLMAP")
  JOINT_ATE=null
  BEST=$(echo "$JOINT" | $PY -c "import json,sys; j=json.load(sys.stdin); l=j.get('largest'); print(l['path'] if l and l['front']>=3 and l['back']>=3 else '')")
  if [ -n "$BEST" ]; then
    "$TREEMORPH" evaluate_trajectory --ground_truth "$ROW/ground_truth.json" \
      --input_path "$BEST" --side auto --alignment sim3 --output "$K/eval_joint.json" \
      > "$K/logs/eval_joint.log" 2>&1
    JOINT_ATE=$(cat "$K/eval_joint.json")
  fi

  # c2: one mapper run per side on the same database, then model_merger.
  side_ms=0
  for side in front back; do
    mkdir -p "$K/$side"
    log "$kind: mapper ($side only)"
    t0=$(now_ms)
    $COLMAP mapper --database_path "$K/db.db" --image_path "$K/images" \
      --image_list_path "$K/list_$side.txt" --output_path "$K/$side" \
      "${MAPPER_OPTS[@]}" > "$K/logs/mapper_$side.log" 2>&1 || true
    side_ms=$(( side_ms + $(now_ms) - t0 ))
  done
  FRONT=$($PY "$EVAL_PY" "$K/front" "$ROW/ground_truth.json" "$COLMAP")
  BACK=$($PY "$EVAL_PY" "$K/back" "$ROW/ground_truth.json" "$COLMAP")
  P1=$(echo "$FRONT" | $PY -c "import json,sys; l=json.load(sys.stdin).get('largest'); print(l['path'] if l else '')")
  P2=$(echo "$BACK" | $PY -c "import json,sys; l=json.load(sys.stdin).get('largest'); print(l['path'] if l else '')")
  MERGE_STATUS="no side model"
  MERGED=null
  MERGED_ATE=null
  merge_ms=0
  if [ -n "$P1" ] && [ -n "$P2" ]; then
    mkdir -p "$K/merged/0"
    log "$kind: model_merger $P1 $P2"
    t0=$(now_ms)
    set +e
    $COLMAP model_merger --input_path1 "$P1" --input_path2 "$P2" \
      --output_path "$K/merged/0" > "$K/logs/model_merger.log" 2>&1
    rc=$?
    set -e
    merge_ms=$(( $(now_ms) - t0 ))
    # COLMAP 3.8 prints "=> Merge succeeded" / "=> Merge failed" and exits 0
    # in both cases (it writes no model on failure).
    MSG=$(grep -E "Merge (succeeded|failed)|Error|Check failed" "$K/logs/model_merger.log" | head -1 | sed 's/^.*\] //')
    MERGE_STATUS="exit $rc: ${MSG:-no message}"
    if [ -f "$K/merged/0/images.bin" ] && grep -q "Merge succeeded" "$K/logs/model_merger.log"; then
      MERGED=$($PY "$EVAL_PY" "$K/merged" "$ROW/ground_truth.json" "$COLMAP")
      "$TREEMORPH" evaluate_trajectory --ground_truth "$ROW/ground_truth.json" \
        --input_path "$K/merged/0" --side auto --alignment sim3 \
        --output "$K/eval_merged.json" > "$K/logs/eval_merged.log" 2>&1 \
        && MERGED_ATE=$(cat "$K/eval_merged.json")
    fi
  fi
  log "$kind: model_merger: $MERGE_STATUS"
  MERGE_JSON=$(printf '%s' "$MERGE_STATUS" | $PY -c 'import json,sys; print(json.dumps(sys.stdin.read()))')
  $PY - >> "$RESULTS" <<PYEOF
import json
null = None
print(json.dumps({"kind": "$kind", "flags": "$(echo $FLAGS) --seed $SEED",
  "frames": {"front": $(wc -l < "$K/list_front.txt"), "back": $(wc -l < "$K/list_back.txt")},
  "pairs": $PAIRS, "extract_s": $extract_ms / 1000, "match_s": $match_ms / 1000,
  "joint": $JOINT, "joint_ate": $JOINT_ATE, "joint_mapper_s": $joint_ms / 1000,
  "front": $FRONT, "back": $BACK, "side_mappers_s": $side_ms / 1000,
  "merge_status": $MERGE_JSON,
  "merged": $MERGED, "merged_ate": $MERGED_ATE, "merge_s": $merge_ms / 1000}))
PYEOF
done

$PY - "$RESULTS" "$WORK/stock_merge.md" "$0 $*" <<'PYEOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
mm = lambda v: "%.1f" % (1000 * v)
def cross(r):
    c = r.get("cross")
    if not c or None in c: return "-"
    return "%s / %s" % (mm(c[0]["ate_rms_m"]), mm(c[1]["ate_rms_m"]))
def per_side(r):
    l = r.get("largest")
    return "%d / %d" % (l["front"], l["back"]) if l else "0 / 0"
out = ["| row | variant | models | frames front / back in the largest (of %s) | "
       "camera ATE RMS, Sim(3) of both sides (mm) | cross-side ATE RMS: back from "
       "front-fit / front from back-fit (mm) | wall time (s) | note |" % "total",
       "|---|---|---|---|---|---|---|---|"]
for r in rows:
    tot = "%d / %d" % (r["frames"]["front"], r["frames"]["back"])
    p = r["pairs"]
    j = r["joint"]
    ate = mm(r["joint_ate"]["ate_rms_m"]) if r["joint_ate"] else "-"
    out.append("| %s | c1 joint | %d | %s (of %s) | %s | %s | %.0f + %.0f + %.0f | "
               "%d same-side / %d cross-side verified pairs (of %d cross tried, max %d inliers) |" % (
        r["kind"], j["num_models"], per_side(j), tot, ate, cross(j),
        r["extract_s"], r["match_s"], r["joint_mapper_s"], p["same"], p["cross"],
        p["cross_tried"], p["cross_max_inliers"]))
    m = r["merged"]
    ate = mm(r["merged_ate"]["ate_rms_m"]) if r["merged_ate"] else "-"
    models = "%d + %d -> %s" % (r["front"]["num_models"], r["back"]["num_models"],
                                m["num_models"] if m else "none")
    fb = "%d / %d" % (r["front"]["largest"]["front"] if r["front"].get("largest") else 0,
                      r["back"]["largest"]["back"] if r["back"].get("largest") else 0)
    out.append("| %s | c2 model_merger | %s | %s (side models) | %s | %s | %.0f + %.0f + %.1f | %s |" % (
        r["kind"], models, per_side(m) if m else fb, ate, cross(m) if m else "-",
        r["extract_s"] + r["match_s"], r["side_mappers_s"], r["merge_s"], r["merge_status"]))
txt = "\n".join(out) + "\n\nRows (synth flags):\n\n" + "\n".join(
    "- %s: `treemorph synth %s`" % (r["kind"], r["flags"]) for r in rows) + \
    "\n\nCommand: `%s`\n" % sys.argv[3]
open(sys.argv[2], "w").write(txt)
print(txt)
PYEOF
