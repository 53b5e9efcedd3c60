#!/usr/bin/env bash
# The hostile-input benchmark (bench/fuzz.md): every libFuzzer harness for
# SECONDS (scripts/fuzz.sh, one harness at a time, nice 19 by default), then
# the import_annotations kill test with KILLS kills. Prints both tables; the
# numbers go into bench/fuzz.md by hand, with the date and the commit.
#
#   scripts/bench_fuzz.sh [SECONDS_PER_HARNESS] [HARNESS ...]
#   KILLS=200 SEED=1 scripts/bench_fuzz.sh 600
# The issue's target is 10 M executions per harness: at the rates of
# bench/fuzz.md that is hours per harness on one core; run it with a long
# SECONDS on an idle machine (or FUZZ_RUNS=10000000).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
SECONDS_PER=${1:-600}
shift || true
KILLS=${KILLS:-200}
SEED=${SEED:-1}

echo "bench_fuzz: $(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git rev-parse --short HEAD)"
status=0
FUZZ_NICE=${FUZZ_NICE:-19} scripts/fuzz.sh "$SECONDS_PER" "$@" || status=1

if [ "$KILLS" -gt 0 ]; then
  TARGET=treemorph scripts/build.sh > /dev/null
  /usr/bin/python3 tests/kill_import_test.py --treemorph "$ROOT/build/treemorph" \
    --colmap "$(command -v colmap)" --kills "$KILLS" --seed "$SEED" \
    --images "${KILL_IMAGES:-300}" || status=1
fi
exit "$status"
