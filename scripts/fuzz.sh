#!/usr/bin/env bash
# Builds the libFuzzer harnesses (fuzz/, clang-14, ASan + UBSan) in their own
# build folder and runs each, one after the other, for SECONDS on a scratch
# copy of its committed corpus fuzz/corpus/<harness>/ (the repository is never
# written). Prints per harness: executions, exec/s, coverage (cov / ft from
# libFuzzer's final stats), corpus size, findings. Exits non-zero when any
# harness crashed, hung (> 10 s on an input), leaked, hit its memory limit or
# made a sanitizer report; the input that did it is kept in the findings
# folder (printed).
#
#   scripts/fuzz.sh            # 5 s per harness
#   scripts/fuzz.sh 3          # the CI smoke run
#   scripts/fuzz.sh 600 images_bin database   # only these harnesses
# Environment:
#   FUZZ_BUILD_DIR  build folder (default ./build-fuzz)
#   FUZZ_OUT        scratch folder for corpora, logs and findings (default: a
#                   new temporary folder, kept only when something was found)
#   FUZZ_RUNS       stop each harness after this many executions instead of
#                   SECONDS (-runs=N; SECONDS still bounds the time)
#   FUZZ_NICE       nice level of the fuzzing runs (default 0)
#   FUZZ_TMPDIR     where harnesses write their per-process input files
#                   (default /dev/shm when writable: no disk I/O per input)
#   FUZZ_ARGS       extra libFuzzer flags
#   JOBS            build jobs (default nproc)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
SECONDS_PER=${1:-5}
shift || true
ONLY=("$@")
BUILD=${FUZZ_BUILD_DIR:-$ROOT/build-fuzz}
JOBS=${JOBS:-$(nproc)}
NICE=${FUZZ_NICE:-0}

scripts/install_deps.sh
if [ ! -f "$BUILD/CMakeCache.txt" ]; then
  generator=()
  if command -v ninja >/dev/null 2>&1; then generator=(-G Ninja); fi
  cmake -S "$ROOT" -B "$BUILD" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release \
    -DTREEMORPH_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++-14 > /dev/null
fi
build_start=$(date +%s)
cmake --build "$BUILD" -j "$JOBS" --target fuzzers > "$BUILD/fuzz_build.log" 2>&1 ||
  { tail -50 "$BUILD/fuzz_build.log"; echo "fuzz.sh: build failed" >&2; exit 1; }
echo "fuzz.sh: harnesses built in $(( $(date +%s) - build_start )) s ($BUILD)"

OUT=${FUZZ_OUT:-}
keep_out=1
if [ -z "$OUT" ]; then
  OUT=$(mktemp -d "${TMPDIR:-/tmp}/treemorph_fuzz_XXXXXX")
  keep_out=0
fi
mkdir -p "$OUT"

export ASAN_OPTIONS="detect_leaks=1:allocator_may_return_null=0${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
if command -v llvm-symbolizer-14 >/dev/null 2>&1; then
  ASAN_SYMBOLIZER_PATH=$(command -v llvm-symbolizer-14)
  export ASAN_SYMBOLIZER_PATH
fi

# The harnesses' per-input files (fuzz/fuzz_util.h: ScratchDir under TMPDIR).
FUZZ_TMPDIR=${FUZZ_TMPDIR:-}
if [ -z "$FUZZ_TMPDIR" ] && [ -d /dev/shm ] && [ -w /dev/shm ]; then
  FUZZ_TMPDIR=/dev/shm
fi

failed=0
total_start=$(date +%s)
printf '%-14s %12s %9s %7s %7s %8s  %s\n' harness executions exec/s cov ft corpus findings
for exe in "$BUILD"/fuzz/*_fuzzer; do
  name=$(basename "$exe" _fuzzer)
  if [ ${#ONLY[@]} -gt 0 ] && [[ ! " ${ONLY[*]} " =~ " $name " ]]; then continue; fi
  corpus=$OUT/corpus/$name
  findings=$OUT/findings/$name
  mkdir -p "$corpus" "$findings"
  if [ -d "$ROOT/fuzz/corpus/$name" ]; then
    cp -r "$ROOT/fuzz/corpus/$name/." "$corpus/"
  fi
  log=$OUT/$name.log
  args=(-max_total_time="$SECONDS_PER" -timeout=10 -rss_limit_mb=2048
        -malloc_limit_mb=2048 -print_final_stats=1
        -artifact_prefix="$findings/")
  if [ -n "${FUZZ_RUNS:-}" ]; then args+=(-runs="$FUZZ_RUNS"); fi
  # shellcheck disable=SC2086
  set +e
  (cd "$OUT" && TMPDIR=${FUZZ_TMPDIR:-${TMPDIR:-/tmp}} nice -n "$NICE" "$exe" "${args[@]}" ${FUZZ_ARGS:-} "$corpus" \
     > "$log" 2>&1)
  rc=$?
  set -e
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  # The last status line: "#N DONE cov: C ft: F corp: ..." (or the last
  # pulse/NEW line when it stopped on a finding).
  status=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(echo "$status" | sed -n 's/.* cov: \([0-9]*\).*/\1/p')
  ft=$(echo "$status" | sed -n 's/.* ft: \([0-9]*\).*/\1/p')
  ncorp=$(find "$corpus" -type f | wc -l)
  found=$(find "$findings" -type f | wc -l)
  what="none"
  if [ "$rc" -ne 0 ] || [ "$found" -gt 0 ]; then
    failed=1
    what=$(grep -m1 -oE 'ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer|UndefinedBehaviorSanitizer)[^(]*|runtime error: .*|uncaught exception|out-of-memory|timeout' "$log" || echo "exit $rc")
    what="$what (rc $rc; $(ls "$findings" | head -3 | tr '\n' ' '); log $log)"
  fi
  printf '%-14s %12s %9s %7s %7s %8s  %s\n' "$name" "${execs:-?}" "${rate:-?}" \
    "${cov:-?}" "${ft:-?}" "$ncorp" "$what"
done
echo "fuzz.sh: ${SECONDS_PER} s per harness, $(( $(date +%s) - total_start )) s in all"
if [ "$failed" -ne 0 ]; then
  echo "fuzz.sh: FINDINGS: inputs, logs and corpora kept in $OUT" >&2
  exit 1
fi
if [ "$keep_out" -eq 0 ]; then rm -rf "$OUT"; fi
echo "fuzz.sh: no crash, timeout, leak or sanitizer report"
