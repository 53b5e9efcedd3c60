#!/usr/bin/env bash
# The single-side SfM paths side by side, on the same rows in the same run:
# scripts/reconstruct_side.sh --sfm fast (odometry poses, guided matches,
# stock point_triangulator) and --sfm stock (sequential matching + mapper),
# each followed by depth_ba (Eq. (2)). Per side: the stage times, s / frame,
# the camera ATE and scale error against ground_truth.json, and the ratio of
# the fast path's time to the stock path's.
#
#   scripts/bench_sfm_paths.sh WORK [PRESET:SEED ...]     (default: default:1)
#   environment: SFMS="fast stock" (the paths to run), SIDES="front back",
#                TREEMORPH (default build/treemorph), OUT (default
#                WORK/sfm_paths.md; bench/sfm_paths.md holds the committed run)
#
# Rows are synthesised into WORK/rows/PRESET-sSEED once; each path's
# workspace is WORK/PATH/PRESET-sSEED. A side already reconstructed there is
# measured again from its files, not re-run (delete the workspace to re-run).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
if [ $# -lt 1 ]; then
  echo "usage: $0 WORK [PRESET:SEED ...]" >&2
  exit 2
fi
WORK=$(realpath -m "$1"); shift
ROWS=("$@")
[ ${#ROWS[@]} -gt 0 ] || ROWS=(default:1)
SFMS=${SFMS:-fast stock}
SIDES=${SIDES:-front back}
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
OUT=${OUT:-$WORK/sfm_paths.md}
export TREEMORPH GLOG_logtostderr=1
mkdir -p "$WORK/rows"
LINES=$WORK/sfm_paths.jsonl
: > "$LINES"

for spec in "${ROWS[@]}"; do
  preset=${spec%%:*}; seed=${spec#*:}
  name=$preset-s$seed
  row=$WORK/rows/$name
  if [ ! -f "$row/ground_truth.json" ]; then
    "$TREEMORPH" synth --preset "$preset" --seed "$seed" --output "$row" > "$WORK/rows/$name.log" 2>&1
  fi
  for sfm in $SFMS; do
    ws=$WORK/$sfm/$name
    mkdir -p "$ws"
    for side in $SIDES; do
      if [ ! -f "$ws/$side/metric/images.bin" ]; then
        t0=$(date +%s.%N)
        /usr/bin/time -f "%M" -o "$ws.$side.maxrss" \
          "$HERE/scripts/reconstruct_side.sh" "$row" "$side" "$ws" --sfm "$sfm" > "$ws.$side.log" 2>&1 ||
          { echo "bench_sfm_paths: $name $side $sfm failed (see $ws.$side.log)" >&2; continue; }
        t1=$(date +%s.%N)
        echo "$t0 $t1" > "$ws/$side/wall.txt"
      fi
      "$TREEMORPH" evaluate_trajectory --ground_truth "$row/ground_truth.json" \
        --side "$side" --input_path "$ws/$side/metric" --output "$ws/$side/ate.json" > /dev/null
      /usr/bin/python3 - "$name" "$side" "$sfm" "$ws" "$LINES" <<'EOF'
import json, sys
name, side, sfm, ws, lines = sys.argv[1:]
d = f"{ws}/{side}"
ate = json.load(open(f"{d}/ate.json"))
stages = {}
for line in open(f"{d}/timings.txt"):
    k, v = line.split()
    stages[k] = stages.get(k, 0.0) + float(v)
t0, t1 = map(float, open(f"{d}/wall.txt").read().split())
try:
    rss = int(open(f"{ws}.{side}.maxrss").read().split()[-1]) / 1024.0
except (OSError, ValueError, IndexError):
    rss = None
rep = json.load(open(f"{d}/depth_ba_report.json"))
rec = {"row": name, "side": side, "sfm": sfm, "wall_s": t1 - t0,
       "stages": stages, "ate_rms_mm": 1000 * ate["ate_rms_m"],
       "scale_error_percent": ate["scale_error_percent"],
       "frames": rep.get("sfm", {}).get("num_frames"),
       "registered": rep["num_images"], "peak_rss_mb": rss,
       "rms_reprojection_px": rep["rms_reprojection_px"]}
open(lines, "a").write(json.dumps(rec) + "\n")
EOF
    done
  done
done

/usr/bin/python3 - "$LINES" "$OUT" <<'EOF'
import json, sys, collections
lines, out = sys.argv[1:]
recs = [json.loads(l) for l in open(lines)]
by = collections.defaultdict(dict)
for r in recs:
    by[(r["row"], r["side"])][r["sfm"]] = r
md = ["# Single-side SfM: fast path against stock COLMAP",
      "",
      "Command: `scripts/bench_sfm_paths.sh WORK " +
      " ".join(sorted({f"{r['row'].rsplit('-s', 1)[0]}:{r['row'].rsplit('-s', 1)[1]}" for r in recs})) +
      "` (2-core machine, no GPU). Each side: `scripts/reconstruct_side.sh ROW SIDE WS --sfm PATH`, then "
      "`treemorph evaluate_trajectory` against ground_truth.json (SE(3), metres as reconstructed).",
      "",
      "| row | side | path | frames registered | wall (s) | s / frame | feature extraction (s) | pairs + matching (s) | triangulation / mapping (s) | depth_ba (s) | ATE (mm) | scale error (%) | peak RSS (MB) | fast / stock time |",
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
for (row, side), paths in sorted(by.items()):
    for sfm in ("fast", "stock"):
        r = paths.get(sfm)
        if not r:
            continue
        st = r["stages"]
        match = st.get("rgbd_sfm", 0) + st.get("vocab_tree_builder", 0) + st.get("sequential_matcher", 0)
        tri = (st.get("point_triangulator", 0) + st.get("point_triangulator_round2", 0) +
               st.get("mapper", 0) + st.get("image_registrator", 0))
        n = r["frames"] or r["registered"]
        ratio = ""
        if sfm == "fast" and "stock" in paths:
            ratio = "%.3f" % (r["wall_s"] / paths["stock"]["wall_s"])
        md.append("| %s | %s | %s | %s / %s | %.0f | %.2f | %.0f | %.0f | %.0f | %.0f | %.2f | %+.3f | %s | %s |" % (
            row, side, sfm, r["registered"], n, r["wall_s"], r["wall_s"] / max(1, n),
            st.get("feature_extractor", 0), match, tri,
            st.get("depth_ba", 0) + st.get("depth_ba_round1", 0),
            r["ate_rms_mm"], r["scale_error_percent"],
            "%.0f" % r["peak_rss_mb"] if r["peak_rss_mb"] else "", ratio))
open(out, "w").write("\n".join(md) + "\n")
print("\n".join(md))
EOF
