#!/usr/bin/env bash
# Synthetic benchmark of the semantic stage (paper Sec. "Trunk Fitting and
# Local Ground Estimation", Eq. (4) and the modified RANSAC), with the
# GROUND-TRUTH camera poses (treemorph gt_model), so that the numbers measure
# this stage alone, without the errors of SfM / depth BA:
#  (a) per-frame trunk diameter error with and without the 2D constraints;
#  (b) local ground normal error;
#  (c) plain vs modified RANSAC success rate (ground region = the annotated
#      shape, and = the whole frame as in the paper, where only the frame
#      number is recorded).
#
#   scripts/bench_semantic_synth.sh [WORK_DIR] [PRESET]
#
# WORK_DIR (default /tmp/treemorph_bench_semantic_synth, outside the repo)
# receives the row (reused when WORK_DIR/row/ground_truth.json exists), the
# GT models, the semantics / report files of every run and the logs.
# PRESET defaults to `default` (8 trees, both sides). Environment: TREEMORPH
# (binary, default build/treemorph), THREADS (default 2), OUT_MD (default
# bench/semantic_synth.md; written only for the default preset unless set).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
WORK=${1:-/tmp/treemorph_bench_semantic_synth}
PRESET=${2:-default}
THREADS=${THREADS:-2}
if [[ "$PRESET" == default ]]; then
  OUT_MD=${OUT_MD:-$HERE/bench/semantic_synth.md}
else
  OUT_MD=${OUT_MD:-$WORK/semantic_synth.md}
fi
ROW=$WORK/row
mkdir -p "$WORK/logs"

if [[ ! -f "$ROW/ground_truth.json" ]]; then
  echo "== synth --preset $PRESET --seed 1 -> $ROW"
  rm -rf "$ROW"
  "$TREEMORPH" synth --preset "$PRESET" --seed 1 --output "$ROW" \
    > "$WORK/logs/synth.log"
fi

# name: extra flags
RUNS=(
  "edges1_prior1_shape:--use_edges 1 --ground_prior 1 --ground_region shape"
  "edges0_prior1_shape:--use_edges 0 --ground_prior 1 --ground_region shape"
  "edges1_prior0_shape:--use_edges 1 --ground_prior 0 --ground_region shape"
  "edges1_prior1_frame:--use_edges 1 --ground_prior 1 --ground_region frame"
  "edges1_prior0_frame:--use_edges 1 --ground_prior 0 --ground_region frame"
  "edges1_fprior1_shape:--use_edges 1 --ground_prior 1 --ground_prior_from_frame 1 --ground_region shape"
  "edges1_fprior1_frame:--use_edges 1 --ground_prior 1 --ground_prior_from_frame 1 --ground_region frame"
)
COMMANDS=$WORK/commands.txt
: > "$COMMANDS"
for side in front back; do
  gt=$WORK/ws/$side/gt_model
  cmd=("$TREEMORPH" gt_model --row_path "$ROW" --side "$side" --output "$gt")
  echo "${cmd[*]}" >> "$COMMANDS"
  "${cmd[@]}" > "$WORK/logs/gt_model_$side.log"
  for run in "${RUNS[@]}"; do
    name=${run%%:*}
    read -r -a flags <<< "${run#*:}"
    out=$WORK/ws/$side/$name
    mkdir -p "$out"
    cmd=("$TREEMORPH" extract_semantics --row_path "$ROW" --side "$side"
         --input_path "$gt" --output "$out/semantics.json"
         --report_path "$out/report.json" --num_threads "$THREADS" "${flags[@]}")
    echo "${cmd[*]}" >> "$COMMANDS"
    echo "== $side $name"
    /usr/bin/time -f "%e s wall, %U s user" -o "$out/time.txt" "${cmd[@]}" \
      | tee "$WORK/logs/extract_${side}_$name.log"
  done
done

/usr/bin/python3 - "$WORK" "$ROW" "$OUT_MD" "$PRESET" "$TREEMORPH" <<'PY'
import json, math, statistics, sys, os
work, row, out_md, preset, exe = sys.argv[1:6]
gt = json.load(open(os.path.join(row, "ground_truth.json")))
trees = {t["id"]: t for t in gt["trees"]}
runs = ["edges1_prior1_shape", "edges0_prior1_shape", "edges1_prior0_shape",
        "edges1_prior1_frame", "edges1_prior0_frame", "edges1_fprior1_shape",
        "edges1_fprior1_frame"]
def unit(v):
    n = math.sqrt(sum(x * x for x in v)); return [x / n for x in v]
def angle(a, b, lines=False):
    a, b = unit(a), unit(b); c = sum(x * y for x, y in zip(a, b))
    if lines: c = abs(c)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))
def stats(errs):
    if not errs: return None
    a = [abs(e) for e in errs]
    return dict(n=len(errs), mean=statistics.mean(a), median=statistics.median(a),
                max=max(a), signed=statistics.mean(errs))
def load(side, run):
    d = os.path.join(work, "ws", side, run)
    return (json.load(open(os.path.join(d, "report.json"))),
            json.load(open(os.path.join(d, "semantics.json"))),
            open(os.path.join(d, "time.txt")).read().strip())
res = {}
for run in runs:
    frame_err, tree_err, axis_err, fits, fit_total = [], [], [], 0, 0
    g_norm, g_off, g_ok, g_total, g_fail = [], [], 0, 0, []
    times = []
    for side in ("front", "back"):
        rep, sem, t = load(side, run); times.append(f"{side} {t}")
        for tr in rep["trees"]:
            g = trees[tr["tree_id"]]; gd = g["trunk"]["diameter_m"]
            for f in tr["frames"]:
                fit_total += 1
                if "diameter_m" in f and not f["status"].startswith(("radius", "invalid", "unreg")):
                    fits += 1
                    frame_err.append(1000 * (f["diameter_m"] - gd))
            if "diameter_m" in tr:
                tree_err.append(1000 * (tr["diameter_m"] - gd))
                axis_err.append(angle(tr["cylinder"]["axis"], g["trunk"]["axis"], True))
            gr = tr["ground"]
            if gr["status"] == "no_ground_annotation": continue
            g_total += 1
            if gr["status"] != "ok":
                g_fail.append(f'{side} {tr["tree_id"]}: {gr["status"]}'); continue
            n_gt = g["ground"]["normal"]; base = g["trunk"]["base"]
            ang = angle(gr["normal"], n_gt)
            n = unit(gr["normal"])
            off = abs(sum(ni * (b - p) for ni, b, p in zip(n, base, gr["point"])))
            g_norm.append(ang); g_off.append(1000 * off)
            if ang <= 5.0 and off <= 0.02: g_ok += 1
            else: g_fail.append(f'{side} {tr["tree_id"]}: {ang:.1f} deg, {1000*off:.0f} mm')
    res[run] = dict(frame=stats(frame_err), tree=stats(tree_err),
                    axis=stats(axis_err), fits=fits, fit_total=fit_total,
                    gnorm=stats(g_norm), goff=stats(g_off), g_ok=g_ok,
                    g_total=g_total, g_fail=g_fail, times=times)
def f1(x): return "-" if x is None else f"{x:.1f}"
def f2(x): return "-" if x is None else f"{x:.2f}"
L = []
L.append("# Semantic stage on a synthetic row (ground-truth poses)\n")
L.append(f"Row: `treemorph synth --preset {preset} --seed 1` ({len(trees)} trees, both sides). "
         "Camera poses: the ground truth (`treemorph gt_model`), so these numbers "
         "isolate the trunk fit and the local ground estimation from SfM and depth-BA "
         "errors. Depth: the raw synthetic depth (noise sigma_z = z^2 0.08 px / (f b), "
         "flying pixels at edges). Errors are against `ground_truth.json`: diameter at the "
         "measurement height (0.30 m along the axis), trunk axis, local ground plane "
         "(least-squares plane of the heightfield within 0.5 m of the trunk base).\n")
L.append("Produced by `scripts/bench_semantic_synth.sh` "
         "(work folder outside the repo; exact commands below).\n")
L.append("## (a) Trunk diameter, with and without the 2D constraints of Eq. (4)\n")
L.append("| fit | frames fitted | per-frame mean abs (mm) | median abs | max abs | signed mean | per-tree mean abs (mm) | per-tree signed | per-tree max abs | axis angle mean / max (deg) |")
L.append("|---|---|---|---|---|---|---|---|---|---|")
for run, label in (("edges1_prior1_shape", "depth + 2D lines (Eq. (4))"),
                   ("edges0_prior1_shape", "depth only")):
    r = res[run]; s = r["frame"] or {}; t = r["tree"] or {}; a = r["axis"] or {}
    L.append(f"| {label} | {r['fits']}/{r['fit_total']} | {f2(s.get('mean'))} | {f2(s.get('median'))} | "
             f"{f2(s.get('max'))} | {f2(s.get('signed'))} | {f2(t.get('mean'))} | {f2(t.get('signed'))} | "
             f"{f2(t.get('max'))} | {f2(a.get('mean'))} / {f2(a.get('max'))} |")
a1 = res["edges1_prior1_shape"]["frame"]; a0 = res["edges0_prior1_shape"]["frame"]
if a1 and a0:
    claim = ("holds" if a0["signed"] > 0 and a0["signed"] > a1["signed"]
             else "does not hold")
    L.append(f"\nThe paper's claim that diameters come out too large without the 2D "
             f"constraints **{claim}** here: signed mean error {a0['signed']:+.2f} mm "
             f"without vs {a1['signed']:+.2f} mm with them.\n")
L.append("Per-frame axis error (single-frame fits, against the ground-truth axis; "
         "the tree axis of the table above comes from the joint refit, see "
         "semantic/side_extraction.h step 3):\n")
L.append("| fit | frames | mean (deg) | median | max |")
L.append("|---|---|---|---|---|")
for run, label in (("edges1_prior1_shape", "depth + 2D lines (Eq. (4))"),
                   ("edges0_prior1_shape", "depth only")):
    errs = []
    for side in ("front", "back"):
        rep = json.load(open(os.path.join(work, "ws", side, run, "report.json")))
        for tr in rep["trees"]:
            ga = trees[tr["tree_id"]]["trunk"]["axis"]
            errs += [angle(f["axis_world"], ga, True) for f in tr["frames"]
                     if "axis_world" in f and not f["status"].startswith(("radius", "invalid", "unreg"))]
    if errs:
        L.append(f"| {label} | {len(errs)} | {statistics.mean(errs):.1f} | "
                 f"{statistics.median(errs):.1f} | {max(errs):.1f} |")
L.append("")
L.append("Per side (signed mean per-frame / per-tree error, mm):\n")
L.append("| side | depth + 2D lines, per frame | per tree | depth only, per frame | per tree |")
L.append("|---|---|---|---|---|")
side_rows = {}
for side in ("front", "back"):
    vals = []
    for run in ("edges1_prior1_shape", "edges0_prior1_shape"):
        rep = json.load(open(os.path.join(work, "ws", side, run, "report.json")))
        fe, te = [], []
        for tr in rep["trees"]:
            gd = trees[tr["tree_id"]]["trunk"]["diameter_m"]
            fe += [1000 * (f["diameter_m"] - gd) for f in tr["frames"]
                   if "diameter_m" in f and not f["status"].startswith(("radius", "invalid", "unreg"))]
            if "diameter_m" in tr: te.append(1000 * (tr["diameter_m"] - gd))
        vals += [statistics.mean(fe) if fe else None, statistics.mean(te) if te else None]
    L.append(f"| {side} | {f2(vals[0])} | {f2(vals[1])} | {f2(vals[2])} | {f2(vals[3])} |")
L.append("\nPer tree (default run: depth + 2D lines, modified RANSAC, annotated shape):\n")
L.append("| side | tree | frames used | diameter (mm) | GT (mm) | error (mm) | depth-only error (mm) | axis error (deg) | ground normal error (deg) | ground offset at base (mm) |")
L.append("|---|---|---|---|---|---|---|---|---|---|")
for side in ("front", "back"):
    rep = json.load(open(os.path.join(work, "ws", side, "edges1_prior1_shape", "report.json")))
    rep0 = {t["tree_id"]: t for t in json.load(open(os.path.join(work, "ws", side, "edges0_prior1_shape", "report.json")))["trees"]}
    for tr in rep["trees"]:
        g = trees[tr["tree_id"]]; gd = g["trunk"]["diameter_m"]
        d = tr.get("diameter_m"); d0 = rep0.get(tr["tree_id"], {}).get("diameter_m")
        ax = angle(tr["cylinder"]["axis"], g["trunk"]["axis"], True) if "cylinder" in tr else None
        gr = tr["ground"]; gn = go = None
        if gr["status"] == "ok":
            gn = angle(gr["normal"], g["ground"]["normal"]); n = unit(gr["normal"])
            go = 1000 * sum(ni * (b - p) for ni, b, p in zip(n, g["trunk"]["base"], gr["point"]))
        L.append(f"| {side} | {tr['tree_id']} | {tr['frames_used']}/{len(tr['frames'])} | "
                 f"{f1(None if d is None else 1000 * d)} | {1000 * gd:.1f} | "
                 f"{f1(None if d is None else 1000 * (d - gd))} | {f1(None if d0 is None else 1000 * (d0 - gd))} | "
                 f"{f2(ax)} | {f2(gn)} | {f1(go)} |")
L.append("")
L.append("## (b), (c) Local ground: plain vs modified RANSAC\n")
L.append("Success: normal within 5 deg of the ground-truth normal AND the plane within "
         "2 cm of the ground-truth trunk base along the estimated normal.\n")
L.append("| RANSAC | ground region | success | normal error mean / median / max (deg) | offset at base mean / max (mm) | failures |")
L.append("|---|---|---|---|---|---|")
for run, rs, reg in (("edges1_prior1_shape", "modified, prior = tree axis (default)", "annotated shape"),
                     ("edges1_fprior1_shape", "modified, prior = nearest frame fit's axis (paper)", "annotated shape"),
                     ("edges1_prior0_shape", "plain", "annotated shape"),
                     ("edges1_prior1_frame", "modified, prior = tree axis (default)", "whole frame"),
                     ("edges1_fprior1_frame", "modified, prior = nearest frame fit's axis (paper)", "whole frame"),
                     ("edges1_prior0_frame", "plain", "whole frame")):
    r = res[run]; g = r["gnorm"] or {}; o = r["goff"] or {}
    fails = "; ".join(r["g_fail"]) if r["g_fail"] else "none"
    L.append(f"| {rs} | {reg} | {r['g_ok']}/{r['g_total']} | {f2(g.get('mean'))} / {f2(g.get('median'))} / "
             f"{f2(g.get('max'))} | {f1(o.get('mean'))} / {f1(o.get('max'))} | {fails} |")
L.append("\n## Notes\n")
L.append("- Per-frame numbers are the single-frame fits of `FitTrunkFrame` (frames "
         "whose fit produced a cylinder, also those the tree combination later "
         "rejected); per-tree numbers are the side's cylinder of "
         "`ExtractSideSemantics` (frame selection + joint refit).")
L.append("- \"plain\" RANSAC turns off both conditions of the modified RANSAC, "
         "but its points are still those within `--ground_max_axis_distance_m` "
         "(1 m) of the tree's trunk axis, as for the modified one.")
L.append("- \"whole frame\": every depth pixel of the ground frame (the paper's "
         "\"only the frame number is recorded\"); \"annotated shape\": the "
         "`ground:T-NN` rectangle the generator draws around the trunk base.")
L.append("- (d) flying pixels removed by `treemorph refine_depth` against the "
         "ground-truth geometry: not measured (needs a ray cast of the GT meshes).")
L.append("\n## Run times\n")
for run in runs:
    L.append(f"- {run}: " + "; ".join(res[run]["times"]))
L.append("\n## Commands\n")
L.append("```")
L.append(f"treemorph synth --preset {preset} --seed 1 --output ROW")
for line in open(os.path.join(work, "commands.txt")):
    L.append(line.rstrip().replace(exe, "treemorph").replace(row, "ROW")
             .replace(work, "WORK"))
L.append("```")
os.makedirs(os.path.dirname(out_md), exist_ok=True)
open(out_md, "w").write("\n".join(L) + "\n")
print("\n".join(L))
PY
echo "wrote $OUT_MD"
