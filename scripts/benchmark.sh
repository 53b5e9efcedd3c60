#!/usr/bin/env bash
# The project's benchmark against the paper: accuracy on synthetic rows with
# ground truth, the time of every stage, and how time and memory scale with
# the row length. Writes bench/RESULTS.md (and the raw JSON lines beside the
# work folder).
#
#   scripts/benchmark.sh [WORK_DIR]
#   environment (defaults):
#     ACCURACY="default:1 default:2 row30:1"   preset:seed rows for accuracy
#     SCALING="4 8 16 30"                      trees per row for scaling
#     FRAMES_PER_TREE=25                       frames per side per tree (scaling)
#     TREEMORPH=build/treemorph
#     RUN_ROW_FROM=""   "NAME:STAGE ...": row NAME runs with --from STAGE
#                       (run_row.sh) (e.g. a row whose SfM was
#                       made by scripts/bench_single_side.sh in the same
#                       WORK_DIR/ws/NAME layout: "row30-s1:refine_depth_front";
#                       its SfM times then come from WS/SIDE/timings.txt)
#     COLLECT_ONLY=""   non-empty: run nothing, collect the tables from the
#                       finished workspaces of WORK_DIR
#   SCALING may name "row30": the row30-s1 row of the accuracy list. A row
#   in both lists runs once.
#
# Every row runs through scripts/run_row.sh (resumable: a second call only
# re-runs what is missing, so the benchmark can be stopped and resumed).
# Times are wall-clock seconds on this machine; the paper's figures are its
# own report on its own hardware (a desktop CPU with a GPU for SIFT).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
WORK=$(realpath -m "${1:-$HERE/bench/benchmark_work}")
ACCURACY=${ACCURACY:-default:1 default:2 row30:1}
SCALING=${SCALING:-4 8 16 30}
FRAMES_PER_TREE=${FRAMES_PER_TREE:-25}
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
export TREEMORPH GLOG_logtostderr=1
mkdir -p "$WORK/rows" "$WORK/ws"
RESULTS=$WORK/results.jsonl
: > "$RESULTS"

run() {  # run KIND NAME SYNTH_ARGS...
  local kind=$1 name=$2; shift 2
  local row=$WORK/rows/$name ws=$WORK/ws/$name
  if [ ! -f "$row/ground_truth.json" ] && [ -z "${COLLECT_ONLY:-}" ]; then
    local t0; t0=$(date +%s)
    "$TREEMORPH" synth "$@" --output "$row" > "$WORK/rows/$name.synth.log" 2>&1
    echo "benchmark: synthesised $name in $(( $(date +%s) - t0 )) s"
  fi
  local rc=0 from=()
  if [ -n "${COLLECT_ONLY:-}" ] || [[ " $RAN " == *" $name "* ]]; then
    # Collect the finished workspace as it is (a row listed twice, e.g. in
    # the accuracy and the scaling lists, runs once).
    if [ ! -f "$ws/measurements.csv" ] ||
       grep -q '"status": "failed"' "$ws/timings.json" 2>/dev/null; then
      rc=1
    fi
    echo "benchmark: $kind $name: collected (no run)"
  else
    for spec in ${RUN_ROW_FROM:-}; do
      if [ "${spec%%:*}" = "$name" ]; then from=(--from "${spec#*:}"); fi
    done
    RAN="$RAN $name"
    "$HERE/scripts/run_row.sh" "$row" "$ws" "${from[@]}" > "$WORK/ws/$name.run.log" 2>&1 || rc=$?
    echo "benchmark: $kind $name: run_row exit $rc (log $WORK/ws/$name.run.log)"
  fi
  /usr/bin/python3 - "$kind" "$name" "$row" "$ws" "$rc" >> "$RESULTS" <<'PYEOF'
import json, os, sys
kind, name, row, ws, rc = sys.argv[1:6]
def load(p):
    try:
        with open(p) as f: return json.load(f)
    except (OSError, ValueError): return None
gt = load(os.path.join(row, "ground_truth.json")) or {}
timings = load(os.path.join(ws, "timings.json")) or {"stages": {}}
# SfM made outside run_row (RUN_ROW_FROM): reconstruct_side.sh's own times.
for side in ("front", "back"):
    st = timings.setdefault("stages", {})
    if st.get("reconstruct_" + side, {}).get("seconds") is not None:
        continue
    try:
        with open(os.path.join(ws, side, "timings.txt")) as f:
            secs = sum(float(l.split()[1]) for l in f if len(l.split()) == 2)
        st["reconstruct_" + side] = {"seconds": round(secs, 3),
                                     "status": "reconstruct_side.sh"}
    except (OSError, ValueError):
        pass
frames = {s: len(gt.get("cameras", {}).get(s, [])) for s in ("front", "back")}
print(json.dumps({"kind": kind, "name": name, "exit": int(rc), "frames": frames,
  "trees": len(gt.get("trees", [])),
  "timings": timings,
  "evaluation": load(os.path.join(ws, "evaluation.json")),
  "alignment": load(os.path.join(ws, "alignment.json"))}))
PYEOF
}

RAN=""
for spec in $ACCURACY; do
  preset=${spec%%:*}; seed=${spec##*:}
  run accuracy "$preset-s$seed" --preset "$preset" --seed "$seed"
done
for n in $SCALING; do
  if [ "$n" = row30 ]; then
    run scaling row30-s1 --preset row30 --seed 1
  elif [ "$n" = 8 ] && [ "$FRAMES_PER_TREE" = 25 ]; then
    # 8 trees x 25 frames is the default preset itself: the same row (and,
    # when the accuracy list has default:1, the same finished workspace).
    run scaling default-s1 --preset default --seed 1
  else
    run scaling "scale-$n" --preset default --seed 1 --trees "$n" \
      --frames_per_side $(( n * FRAMES_PER_TREE ))
  fi
done

CMD="ACCURACY=\"$ACCURACY\" SCALING=\"$SCALING\""
if [ -n "${RUN_ROW_FROM:-}" ]; then CMD="$CMD RUN_ROW_FROM=\"$RUN_ROW_FROM\""; fi
if [ -n "${COLLECT_ONLY:-}" ]; then CMD="$CMD COLLECT_ONLY=1"; fi
/usr/bin/python3 - "$RESULTS" "$HERE/bench/RESULTS.md" "$CMD scripts/benchmark.sh" <<'PYEOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
cmd = sys.argv[3]
out = ["# treemorph benchmark against the paper\n",
       "Command: `%s` (2-core Debian 12 machine, no GPU). Rows are synthetic "
       "(`treemorph synth`), so every figure is against exact ground truth; "
       "the paper's figures are on real trees and its own hardware.\n" % cmd]

def s(ev, q, key="mean_abs_error"):
    try:
        v = ev["summary"][q][key]
        return v
    except (KeyError, TypeError):
        return None

def f(v, scale=1.0, prec=1):
    return "-" if v is None else ("%.*f" % (prec, v * scale))

out.append("## Accuracy\n")
out.append("| row | trees measured | diameter mean / max abs err (mm) | front only mean (mm) | back only mean (mm) | height mean / max abs err (cm) | alpha volume mean abs err (%) | hull volume mean abs err (%) | cylinder volume mean abs err (%) | run |")
out.append("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    if r["kind"] != "accuracy": continue
    ev = r["evaluation"]
    n = s(ev, "trunk_diameter", "num_compared")
    out.append("| %s | %s/%d | %s / %s | %s | %s | %s / %s | %s | %s | %s | %s |" % (
        r["name"], "-" if n is None else n, r["trees"],
        f(s(ev, "trunk_diameter"), 1000), f(s(ev, "trunk_diameter", "max_abs_error"), 1000),
        f(s(ev, "trunk_diameter_front_only"), 1000), f(s(ev, "trunk_diameter_back_only"), 1000),
        f(s(ev, "tree_height"), 100), f(s(ev, "tree_height", "max_abs_error"), 100),
        f(s(ev, "canopy_volume_alpha")), f(s(ev, "canopy_volume_convex_hull")),
        f(s(ev, "canopy_volume_cylinder")), "ok" if r["exit"] == 0 else "FAILED (exit %d)" % r["exit"]))
out.append("| paper (real trees) | | 4.9 mean | | | 3.8 mean | | | | |")
out.append("\nTargets on synthetic rows with the default noise: diameter within 2 mm mean, height within 2 cm mean, convex-hull volume within 3 %.\n")

def stage_time(t, names):
    if not t: return None
    tot = 0.0; any_ = False
    for n in names:
        v = t.get("stages", {}).get(n, {}).get("seconds")
        if isinstance(v, (int, float)): tot += v; any_ = True
    return tot if any_ else None

groups = [("SfM + depth BA, front", ["reconstruct_front"]),
          ("SfM + depth BA, back", ["reconstruct_back"]),
          ("depth refinement (both)", ["refine_depth_front", "refine_depth_back"]),
          ("annotations + semantics (both)", ["annotations_front", "annotations_back", "semantics_front", "semantics_back"]),
          ("alignment (align_sides)", ["align_sides"]),
          ("semantic BA", ["semantic_ba"]),
          ("cloud + Eq. (8)", ["fuse_cloud", "build_trees"]),
          ("morphology + report", ["measure_trees", "report", "evaluate"])]
paper = {"SfM + depth BA, front": "~900 (15 min)", "SfM + depth BA, back": "~900 (15 min)",
         "alignment (align_sides)": "~180 (3 min)", "semantic BA": "~480 (8 min)"}
out.append("## Time per stage (s)\n")
names = [r["name"] for r in rows]
out.append("| stage | " + " | ".join(names) + " | paper |")
out.append("|---|" + "---|" * len(names) + "---|")
for label, st in groups:
    out.append("| %s | %s | %s |" % (label, " | ".join(f(stage_time(r["timings"], st), 1, 0) for r in rows), paper.get(label, "")))
all_stages = [n for _, st in groups for n in st] + ["validate"]
out.append("| **total** | %s | ~2400 (40 min incl. 2 x 15 min SfM) |" % " | ".join(f(stage_time(r["timings"], all_stages), 1, 0) for r in rows))

out.append("\n## Scaling with the row length\n")
out.append("| trees | frames (both sides) | total (s) | s / frame | SfM s / frame | semantic BA (s) | peak memory (MB, largest stage) | stage with the peak |")
out.append("|---|---|---|---|---|---|---|---|")
for r in rows:
    if r["kind"] != "scaling": continue
    t = r["timings"] or {}
    nf = r["frames"]["front"] + r["frames"]["back"]
    tot = stage_time(t, all_stages)
    sfm = stage_time(t, ["reconstruct_front", "reconstruct_back"])
    peak, peak_stage = None, "-"
    for n, v in (t.get("stages") or {}).items():
        m = v.get("peak_rss_mb")
        if isinstance(m, (int, float)) and (peak is None or m > peak):
            peak, peak_stage = m, n
    out.append("| %d | %d | %s | %s | %s | %s | %s | %s |" % (
        r["trees"], nf, f(tot, 1, 0), f(tot / nf if tot else None, 1, 2),
        f(sfm / nf if sfm else None, 1, 2), f(stage_time(t, ["semantic_ba"]), 1, 0),
        f(peak, 1, 0), peak_stage))
out.append("\nSequential matching with a fixed overlap and loop detection at a fixed period is linear in the number of frames; the incremental mapper's repeated global bundle adjustments grow faster than linearly; the semantic BA is one sparse problem over all cameras and points (linear solver cost grows with the row).\n")
open(sys.argv[2], "w").write("\n".join(out) + "\n")
print("\n".join(out))
PYEOF
