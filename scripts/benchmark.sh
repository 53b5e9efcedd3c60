#!/usr/bin/env bash
# The project's benchmark against the paper: accuracy on synthetic rows with
# ground truth, the time of every stage, and how time and memory scale with
# the row length. Writes its tables into bench/RESULTS.md, between the
# "benchmark.sh begin/end" markers (the notes around them are kept), and the
# raw JSON lines into WORK_DIR/results.jsonl.
#
#   scripts/benchmark.sh [WORK_DIR]
#   environment (defaults):
#     ACCURACY="default:1 default:2 row30:1"   preset:seed rows for accuracy
#     SCALING="4 8 16 30"                      trees per row for scaling
#     FRAMES_PER_TREE=25                       frames per side per tree (scaling)
#     SFMS="fast"                              SfM paths to run every row with
#                       ("fast stock": both, in this one script; a stock
#                       row's workspace is WORK_DIR/ws/NAME-stock, its
#                       config.json says "reconstruct": {"sfm": "stock"})
#     TREEMORPH=build/treemorph
#     RUN_ROW_FROM=""   "NAME:STAGE ...": row NAME runs with --from STAGE
#                       (run_row.sh) (e.g. a row whose SfM was
#                       made by scripts/bench_single_side.sh in the same
#                       WORK_DIR/ws/NAME layout: "row30-s1:refine_depth_front";
#                       its SfM times then come from WS/SIDE/timings.txt)
#     RESULTS_MD=bench/RESULTS.md   the file whose generated block is replaced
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
SFMS=${SFMS:-fast}
RESULTS_MD=${RESULTS_MD:-$HERE/bench/RESULTS.md}
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
export TREEMORPH GLOG_logtostderr=1
mkdir -p "$WORK/rows" "$WORK/ws"
RESULTS=$WORK/results.jsonl
: > "$RESULTS"

run() {  # run KIND NAME SYNTH_ARGS...: the row, once per SfM path of SFMS
  local kind=$1 name=$2 sfm; shift 2
  for sfm in $SFMS; do run_one "$kind" "$name" "$sfm" "$@"; done
}

run_one() {  # run_one KIND NAME SFM SYNTH_ARGS...
  local kind=$1 name=$2 sfm=$3; shift 3
  local row=$WORK/rows/$name ws=$WORK/ws/$name key=$name
  if [ "$sfm" != fast ]; then ws=$WORK/ws/$name-$sfm; key=$name-$sfm; fi
  if [ ! -f "$row/ground_truth.json" ] && [ -z "${COLLECT_ONLY:-}" ]; then
    local t0; t0=$(date +%s)
    "$TREEMORPH" synth "$@" --output "$row" > "$WORK/rows/$name.synth.log" 2>&1
    echo "benchmark: synthesised $name in $(( $(date +%s) - t0 )) s"
  fi
  local rc=0 from=()
  if [ -n "${COLLECT_ONLY:-}" ] && [ ! -d "$ws" ]; then
    echo "benchmark: $kind $key: no workspace $ws, left out of the tables"
    return 0
  fi
  if [ -n "${COLLECT_ONLY:-}" ] || [[ " $RAN " == *" $key "* ]]; then
    # Collect the finished workspace as it is (a row listed twice, e.g. in
    # the accuracy and the scaling lists, runs once).
    if [ ! -f "$ws/measurements.csv" ] ||
       grep -q '"status": "failed"' "$ws/timings.json" 2>/dev/null; then
      rc=1
    fi
    echo "benchmark: $kind $key: collected (no run)"
  else
    for spec in ${RUN_ROW_FROM:-}; do
      if [ "${spec%%:*}" = "$key" ]; then from=(--from "${spec#*:}"); fi
    done
    RAN="$RAN $key"
    mkdir -p "$ws"
    if [ ! -f "$ws/config.json" ]; then
      echo "{\"reconstruct\": {\"sfm\": \"$sfm\"}}" > "$ws/config.json"
    fi
    "$HERE/scripts/run_row.sh" "$row" "$ws" "${from[@]}" > "$WORK/ws/$key.run.log" 2>&1 || rc=$?
    echo "benchmark: $kind $key: run_row exit $rc (log $WORK/ws/$key.run.log)"
  fi
  /usr/bin/python3 - "$kind" "$name" "$row" "$ws" "$rc" "$sfm" >> "$RESULTS" <<'PYEOF'
import json, os, sys
kind, name, row, ws, rc, sfm = sys.argv[1:7]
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
print(json.dumps({"kind": kind, "name": name, "sfm": sfm, "exit": int(rc), "frames": frames,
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

CMD="ACCURACY=\"$ACCURACY\" SCALING=\"$SCALING\" SFMS=\"$SFMS\""
if [ -n "${RUN_ROW_FROM:-}" ]; then CMD="$CMD RUN_ROW_FROM=\"$RUN_ROW_FROM\""; fi
if [ -n "${COLLECT_ONLY:-}" ]; then CMD="$CMD COLLECT_ONLY=1"; fi
/usr/bin/python3 - "$RESULTS" "$RESULTS_MD" "$CMD scripts/benchmark.sh" <<'PYEOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
for r in rows:
    r.setdefault("sfm", "fast")
    r["label"] = r["name"] + ("" if r["sfm"] == "fast" else " (%s SfM)" % r["sfm"])
# Each row once (a row of both the accuracy and the scaling list appears
# twice in the JSON lines).
first = {}
for r in rows:
    first.setdefault(r["label"], r)
uniq = list(first.values())
cmd = sys.argv[3]
out = ["Command: `%s` (2-core Debian 12 machine, no GPU). Rows are synthetic "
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
for r in uniq:
    ev = r["evaluation"]
    n = s(ev, "trunk_diameter", "num_compared")
    out.append("| %s | %s/%d | %s / %s | %s | %s | %s / %s | %s | %s | %s | %s |" % (
        r["label"], "-" if n is None else n, r["trees"],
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
names = [r["label"] for r in uniq]
out.append("| stage | " + " | ".join(names) + " | paper |")
out.append("|---|" + "---|" * len(names) + "---|")
for label, st in groups:
    out.append("| %s | %s | %s |" % (label, " | ".join(f(stage_time(r["timings"], st), 1, 0) for r in uniq), paper.get(label, "")))
all_stages = [n for _, st in groups for n in st] + ["validate"]
out.append("| **total** | %s | ~2400 (40 min incl. 2 x 15 min SfM) |" % " | ".join(f(stage_time(r["timings"], all_stages), 1, 0) for r in uniq))

out.append("\n## Scaling with the row length\n")
per_frame = [("SfM", ["reconstruct_front", "reconstruct_back"]),
             ("refine_depth", ["refine_depth_front", "refine_depth_back"]),
             ("semantic BA", ["semantic_ba"]),
             ("rest", ["validate", "annotations_front", "annotations_back", "semantics_front",
                       "semantics_back", "align_sides", "fuse_cloud", "build_trees",
                       "measure_trees", "report", "evaluate"])]
totals = {(r["name"], r["sfm"]): stage_time(r["timings"], all_stages) for r in rows}
out.append("| trees | SfM path | frames (both sides) | total (s) | s / frame | " +
           " | ".join("%s s / frame" % l for l, _ in per_frame) +
           " | time / stock path's | peak memory (MB, largest stage) | stage with the peak |")
out.append("|---|---|---|---|---|" + "---|" * len(per_frame) + "---|---|---|")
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
    stock = totals.get((r["name"], "stock"))
    ratio = "-" if (r["sfm"] == "stock" or not stock or not tot) else "%.2f" % (tot / stock)
    pf = [stage_time(t, st) for _, st in per_frame]
    out.append("| %d | %s | %d | %s | %s | %s | %s | %s | %s |" % (
        r["trees"], r["sfm"], nf, f(tot, 1, 0), f(tot / nf if tot else None, 1, 2),
        " | ".join(f(v / nf if v else None, 1, 2) for v in pf),
        ratio, f(peak, 1, 0), peak_stage))
out.append("\nA stage is linear in the frames where its s / frame stays flat as the row grows. The stock path's mapper (repeated global bundle adjustments) grows faster than linearly; the fast path chooses a fixed number of partners per frame; the semantic BA is one sparse problem over all cameras and points.\n")
# Only the generated block of bench/RESULTS.md is replaced; the notes of
# earlier sessions around it stay.
BEGIN, END = "<!-- benchmark.sh begin -->", "<!-- benchmark.sh end -->"
block = BEGIN + "\n" + "\n".join(out) + "\n" + END
try:
    old = open(sys.argv[2]).read()
except OSError:
    old = "# treemorph benchmark against the paper\n\n" + BEGIN + "\n" + END + "\n"
if BEGIN in old and END in old:
    new = old[:old.index(BEGIN)] + block + old[old.index(END) + len(END):]
else:
    new = old.rstrip("\n") + "\n\n" + block + "\n"
tmp = sys.argv[2] + ".tmp"
open(tmp, "w").write(new)
import os
os.replace(tmp, sys.argv[2])
print("\n".join(out))
PYEOF
