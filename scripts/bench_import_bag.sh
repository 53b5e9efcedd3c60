#!/usr/bin/env bash
# Time of `treemorph import_bag` per 1000 frames: writes a synthetic
# librealsense-layout bag (640x480 rgb8 colour + unaligned 640x480 z16 depth
# from a second camera, `treemorph synth_bag`) and imports it with depth
# registration, once keeping every frame and once every 3rd.
#
#   scripts/bench_import_bag.sh WORK [NUM_FRAMES]
#
# WORK receives bench.bag (about 1.5 GB for 1000 frames) and the rows; it is
# removed again unless KEEP=1. TREEMORPH (default build/treemorph).
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
TREEMORPH=${TREEMORPH:-$HERE/build/treemorph}
export GLOG_logtostderr=1
if [[ $# -lt 1 ]]; then
  sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
WORK=$(realpath -m "$1")
N=${2:-1000}
mkdir -p "$WORK"
cleanup() { [[ "${KEEP:-0}" == 1 ]] || rm -rf "$WORK/bench.bag" "$WORK/row_every1" "$WORK/row_every3"; }
trap cleanup EXIT
t0=$EPOCHREALTIME
"$TREEMORPH" synth_bag --output "$WORK/bench.bag" --num_frames "$N" --layout librealsense
t1=$EPOCHREALTIME
echo "synth_bag: $N frames, $(du -m "$WORK/bench.bag" | cut -f1) MB, $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b - a}') s"
for every in 1 3; do
  rm -rf "$WORK/row_every$every"
  s=$EPOCHREALTIME
  "$TREEMORPH" import_bag --bag "$WORK/bench.bag" --row_path "$WORK/row_every$every" \
    --side front --every "$every" | grep -v '^import_bag: ' || { echo "import_bag failed" >&2; exit 1; }
  e=$EPOCHREALTIME
  awk -v a="$s" -v b="$e" -v n="$N" -v k="$every" 'BEGIN{printf "import_bag --every %d: %.1f s for %d frames in the bag = %.1f s per 1000 bag frames\n", k, b - a, n, (b - a) * 1000 / n}'
done
