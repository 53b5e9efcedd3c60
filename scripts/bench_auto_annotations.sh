#!/usr/bin/env bash
# The automatic annotation path against the hand annotations, on the same
# rows and the same SfM (issue: rows without annotations).
#   scripts/bench_auto_annotations.sh WORK [ROW_NAME ...]
# For each NAME (default: default-s1 default-s2 default-s3 row30-s1
# hard-s1): WORK/rows/NAME is the row with its annotations (made with
# `treemorph synth --preset PRESET --seed N` when missing, NAME = PRESET-sN)
# and WORK/ws/NAME its annotated run (run_row.sh when it has no
# measurements.csv; benchmark.sh leaves the same layout). The automatic run:
# WORK/rows/NAME-auto is the row without annotation folders (colour and
# depth linked), WORK/ws/NAME-auto starts from a copy of the annotated
# run's SfM (sparse/, metric/, database.db) and runs run_row.sh --from
# detect_trunks_front, so the two runs differ only in where the trunks come
# from. Then scripts/diagnostics/trunk_detection_eval.py (detections and
# association against the truth) and evaluate_measurements
# --match_by_position; the table goes to bench/auto_annotations.md
# (OUT=... to write elsewhere). RERUN_MANUAL=1 (the default) first re-runs
# the annotated workspace from refine_depth_front with the same binary, so
# that both columns come from the same code. TABLE_ONLY=1 only writes the
# table from the evaluations already in WORK/eval.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
WORK=${1:?usage: bench_auto_annotations.sh WORK [ROW_NAME ...]}
shift
NAMES=("$@")
[ ${#NAMES[@]} -gt 0 ] || NAMES=(default-s1 default-s2 default-s3 row30-s1 hard-s1)
TM=${TREEMORPH:-$ROOT/build/treemorph}
OUT=${OUT:-$ROOT/bench/auto_annotations.md}
PY=/usr/bin/python3
mkdir -p "$WORK/rows" "$WORK/ws" "$WORK/eval"
export TREEMORPH=$TM GLOG_logtostderr=1
for n in "${NAMES[@]}"; do
  [ "${TABLE_ONLY:-0}" = 1 ] && break
  row=$WORK/rows/$n; ws=$WORK/ws/$n
  if [ ! -f "$row/rig.json" ]; then
    preset=${n%-s*}; seed=${n##*-s}
    "$TM" synth --preset "$preset" --seed "$seed" --output "$row" \
      > "$WORK/rows/$n.synth.log" 2>&1
  fi
  if [ ! -f "$ws/measurements.csv" ]; then
    "$ROOT/scripts/run_row.sh" "$row" "$ws" > "$WORK/ws/$n.run.log" 2>&1 ||
      { echo "bench_auto_annotations: $n: the annotated run failed (see $WORK/ws/$n.run.log)"; continue; }
  elif [ "${RERUN_MANUAL:-1}" = 1 ]; then
    "$ROOT/scripts/run_row.sh" "$row" "$ws" --from refine_depth_front \
      > "$WORK/ws/$n.rerun.log" 2>&1 ||
      { echo "bench_auto_annotations: $n: the annotated re-run failed (see $WORK/ws/$n.rerun.log)"; continue; }
  fi
  arow=$WORK/rows/$n-auto; aws=$WORK/ws/$n-auto
  rm -rf "$arow"; mkdir -p "$arow"
  cp "$row/rig.json" "$arow/"
  [ -f "$row/ground_truth.json" ] && cp "$row/ground_truth.json" "$arow/"
  for s in front back; do
    mkdir -p "$arow/$s" "$aws/$s"
    ln -sfn "$(cd "$row/$s/color" && pwd)" "$arow/$s/color"
    ln -sfn "$(cd "$row/$s/depth" && pwd)" "$arow/$s/depth"
    rm -rf "$aws/$s/sparse" "$aws/$s/metric"
    cp -r "$ws/$s/sparse" "$ws/$s/metric" "$aws/$s/"
    cp "$ws/$s/database.db" "$aws/$s/"
  done
  if ! "$ROOT/scripts/run_row.sh" "$arow" "$aws" --from detect_trunks_front \
      > "$WORK/ws/$n-auto.run.log" 2>&1; then
    echo "bench_auto_annotations: $n: the automatic run failed (see $WORK/ws/$n-auto.run.log)"
  fi
  [ -f "$aws/trunk_association.json" ] &&
    $PY "$ROOT/scripts/diagnostics/trunk_detection_eval.py" "$arow" "$aws" \
      --json "$WORK/eval/$n-detection.json" || true
  [ -f "$aws/measurements.csv" ] &&
    "$TM" evaluate_measurements --measurements "$aws/measurements.csv" \
      --ground_truth "$arow/ground_truth.json" --match_by_position "$aws/merged" \
      --output "$WORK/eval/$n-auto-evaluation.json" > /dev/null || true
  [ -f "$ws/evaluation.json" ] && cp "$ws/evaluation.json" "$WORK/eval/$n-manual-evaluation.json"
done

$PY - "$WORK" "$OUT" "${NAMES[@]}" <<'PYEOF'
import json, os, sys
work, out, names = sys.argv[1], sys.argv[2], sys.argv[3:]
def load(p):
    try:
        return json.load(open(p))
    except (OSError, ValueError):
        return None
def figs(e):
    if not e:
        return "-", "-", "-"
    s = e["summary"]
    def f(k, scale, fmt):
        v = s.get(k, {}).get("mean_abs_error")
        return fmt % (v * scale) if v is not None else "-"
    return (f("trunk_diameter", 1000, "%.2f"), f("tree_height", 100, "%.2f"),
            f("canopy_volume_convex_hull", 1, "%.2f"))
rows = []
for n in names:
    d = load(os.path.join(work, "eval", n + "-detection.json"))
    m = load(os.path.join(work, "eval", n + "-manual-evaluation.json"))
    a = load(os.path.join(work, "eval", n + "-auto-evaluation.json"))
    t = load(os.path.join(work, "ws", n + "-auto", "timings.json")) or {}
    st = t.get("stages", {})
    det_s = "/".join("%.1f" % st[k]["seconds"] for k in
                     ("detect_trunks_front", "detect_trunks_back") if k in st)
    if d:
        f, b = d["sides"]["front"], d["sides"]["back"]
        found = "%d/%d, %d/%d" % (f["trees_found"], f["trees_visible"],
                                  b["trees_found"], b["trees_visible"])
        posts = "%d/%d, %d/%d" % (f["posts_detected_correct"], f["posts_true"],
                                  b["posts_detected_correct"], b["posts_true"])
        false = "%d, %d; %d in the final list" % (
            len(f["false_trees"]), len(b["false_trees"]),
            len(d["association"].get("false_trees", [])))
        r = d["association"]
        assoc = "%d/%d (%d seen by both)%s" % (
            r["correct"], r["paired"], r["both_visible"],
            ", ambiguous" if r["ambiguous"] else "")
    else:
        found = posts = false = assoc = "failed"
    (md, mh, mv), (ad, ah, av) = figs(m), figs(a)
    na = a["summary"]["trunk_diameter"]["num_compared"] if a else 0
    nm = m["summary"]["trunk_diameter"]["num_compared"] if m else 0
    rows.append("| %s | %s | %s | %s | %s | %s / %s / %s (%d) | %s / %s / %s (%d) | %s |" % (
        n, found, posts, false, assoc, md, mh, mv, nm, ad, ah, av, na, det_s or "-"))
text = """# The automatic annotation path against the hand annotations

Command: `scripts/bench_auto_annotations.sh WORK %s` (synthetic rows, exact
truth; the automatic run starts from a copy of the annotated run's SfM, so
the two differ only in where the trunks come from). Trees found: detections
within 0.15 m of a true trunk that the side captured, per side (front,
back); posts: detected posts within 0.15 m of a true post / true posts;
false trees: trunks a side's detector reported where no true trunk stands (a
post, a stake or nothing), and those left in the final tree list after
associate_trunks (which drops a one-side trunk standing where the other
side found a post); association: trees paired front-back whose two stems are the same
true tree. Errors: mean absolute diameter (mm) / height (cm) / convex-hull
volume (%%) and the number of trees compared; the automatic run's trees are
matched to the truth by position (`evaluate_measurements
--match_by_position`).

| row | trees found (front, back) | posts found (front, back) | false trees (front, back) | association correct | annotated: diameter / height / hull | automatic: diameter / height / hull | detection (s, front/back) |
|---|---|---|---|---|---|---|---|
%s
""" % (" ".join(names), "\n".join(rows))
tmp = out + ".tmp"
open(tmp, "w").write(text)
os.replace(tmp, out)
print(text)
PYEOF
