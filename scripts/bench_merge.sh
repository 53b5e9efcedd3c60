#!/usr/bin/env bash
# Benchmark of merging the two sides of a row (issue 6).
#
#   scripts/bench_merge.sh [OUT_DIR] [SEED]
#   defaults: OUT_DIR=bench/merge_work  SEED=1
#
# `treemorph bench_merge` (merge/merge_benchmark.h) on synthetic two-sided
# rows with exact ground truth, no SfM: a row of 8 trees (the `default`
# preset's tree count) and a row of 30 trees, without and with drift
# injected into the back side (merge/drift.h; "default" = DriftOptions
# defaults, 1 deg per 10 m + 2 mm/sqrt(m) random walk; "strong" = 3 deg per
# 10 m + 4 mm/sqrt(m), the drift of SemanticBa.RemovesInjectedDriftMisalignment).
# Variants: (a) initial transformation only, (b) (a) + rigid point-to-point
# ICP (PCL) of the two sides' dense clouds, (d) (a) + semantic BA, (d0)
# Eq. (9) without the pre-alignment stage. Variant (c) (stock COLMAP on both
# sides jointly + model_merger) needs real SfM rows and is run separately.
# Writes OUT_DIR/*.json and bench/merge.md (table + the exact commands).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
OUT=$(realpath -m "${1:-$HERE/bench/merge_work}")
SEED=${2:-1}
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
PY=/usr/bin/python3
mkdir -p "$OUT"
COMMANDS=$OUT/commands.txt
: > "$COMMANDS"

run() {  # name, then bench_merge options
  local name=$1; shift
  local cmd=("$TREEMORPH" bench_merge --seed "$SEED" --drift_seed "$SEED" \
             --num_threads 1 --output "$OUT/$name.json" "$@")
  echo "${cmd[*]}" | sed "s|$HERE/||g" >> "$COMMANDS"
  echo "== $name"
  "${cmd[@]}" > /dev/null
}

for trees in 8 30; do
  run "t${trees}_none" --num_trees "$trees" --drift 0
  run "t${trees}_default" --num_trees "$trees" --drift 1
  run "t${trees}_strong" --num_trees "$trees" --drift 1 \
      --drift_yaw_deg_per_10m 3 --drift_walk_sigma_m_per_sqrt_m 0.004
done

INVOCATION="TREEMORPH=$TREEMORPH scripts/bench_merge.sh $OUT $SEED"
"$PY" - "$OUT" "$COMMANDS" "$HERE/bench/merge.md" "$SEED" "$INVOCATION" <<'PYEOF'
import json, os, sys
out, commands, md, seed, invocation = sys.argv[1:6]
names = [f"t{t}_{d}" for t in (8, 30) for d in ("none", "default", "strong")]
rows = []
for n in names:
    j = json.load(open(os.path.join(out, n + ".json")))
    drift = n.split("_")[1]
    disp = j.get("drift_max_camera_displacement_m", 0.0) * 1000
    for v in j["variants"]:
        rows.append((j["num_trees"], drift, disp, v))
mm = lambda x: f"{x * 1000:.2f}"
lines = [
    "# Merging the two sides: initial transformation vs ICP vs semantic BA",
    "",
    "Synthetic two-sided rows with exact ground truth "
    "(`merge/synthetic_two_sided.h`, 1 m tree spacing, 640x480 pinhole "
    "camera at 1.6 m every 0.2 m, 0.3 px / 2 mm depth / 1 mm annotation "
    "noise), each side first adjusted alone with Eq. (2), then drift "
    "injected into the back side (`merge/drift.h`). Seed " + seed +
    ". Produced by `scripts/bench_merge.sh` (`treemorph bench_merge`, "
    "`merge/merge_benchmark.h`).",
    "",
    "Variants: **a** initial transformation only (Eqs. (5)-(7)); "
    "**b** a + rigid point-to-point ICP (PCL `IterativeClosestPoint`, "
    "2 cm voxel grid, 0.1 m correspondence cut-off) of the back side's dense "
    "surface cloud (ground, trunks, canopy leaves) onto the front's; "
    "**d** a + treemorph semantic BA (Eq. (9), default options, with the "
    "pre-alignment stage); **d0** Eq. (9) solved directly from a (no "
    "pre-alignment: the behaviour before issue 6). "
    "**c** (stock COLMAP mapping both sides jointly + `model_merger`) needs "
    "real SfM rows: see the single run on real data; it is not in this "
    "synthetic table.",
    "",
    "Trunk: axis misalignment front vs back at the measurement height "
    "(`alignment_metrics.h`). ATE: RMS (max) of every camera of both sides "
    "against the truth after one SE(3) of the whole merged row. Time: wall "
    "time of the variant including the initial transformation, 1 Ceres "
    "thread, on a shared 2-core machine.",
    "",
    "| trees | drift (max camera displacement) | variant | trunk mean (mm) "
    "| trunk max (mm) | camera ATE RMS (max) (mm) | time (s) | note |",
    "|---|---|---|---|---|---|---|---|",
]
for trees, drift, disp, v in rows:
    d = drift if drift == "none" else f"{drift} ({disp:.0f} mm)"
    lines.append(
        f"| {trees} | {d} | {v['variant']} | {mm(v['trunk_mean_m'])} "
        f"| {mm(v['trunk_max_m'])} | {mm(v['ate_rms_m'])} "
        f"({mm(v['ate_max_m'])}) | {v['time_s']:.1f} | {v['note']} |")
lines += ["", "Run as `" + invocation + "` (from the repository root); "
          "the commands it ran:", "", "```"]
lines += [l.strip() for l in open(commands) if l.strip()]
lines += ["```", ""]
tmp = md + ".tmp"
with open(tmp, "w") as f:
    f.write("\n".join(lines))
os.replace(tmp, md)
print("wrote", md)
PYEOF
