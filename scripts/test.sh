#!/usr/bin/env bash
# Installs missing dependencies, builds treemorph (Release, all cores) and
# runs the whole test suite with ctest. Exits non-zero on any failure.
#   scripts/test.sh            # build in ./build and test
#   BUILD_DIR=/tmp/b scripts/test.sh
#   CTEST_ARGS="-R model_io" scripts/test.sh
#   scripts/test.sh --sanitize # ASan + UBSan build (clang-14) in
#                              # ./build-sanitize, every test run under it
# With --sanitize any AddressSanitizer / UndefinedBehaviorSanitizer / leak
# report fails the test that triggered it; third-party reports only are
# suppressed, in scripts/sanitizer/ (each with the reason).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

SANITIZE=0
for arg in "$@"; do
  case "$arg" in
    --sanitize) SANITIZE=1 ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown argument '$arg'" >&2; exit 2 ;;
  esac
done

if [ "$SANITIZE" = 1 ]; then
  BUILD_DIR=${BUILD_DIR:-$ROOT/build-sanitize}
  # The flags are set by the CMake option TREEMORPH_SANITIZE (CMakeLists.txt).
  CMAKE_ARGS="-DTREEMORPH_SANITIZE=ON -DCMAKE_CXX_COMPILER=clang++-14"
  export CMAKE_ARGS
  sup="$ROOT/scripts/sanitizer"
  export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:halt_on_error=1:detect_odr_violation=0${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
  export LSAN_OPTIONS="suppressions=$sup/lsan.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
  export UBSAN_OPTIONS="suppressions=$sup/ubsan.supp:print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
  if command -v llvm-symbolizer-14 >/dev/null 2>&1; then
    export ASAN_SYMBOLIZER_PATH=$(command -v llvm-symbolizer-14)
  fi
fi
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
JOBS=${JOBS:-$(nproc)}
export BUILD_DIR JOBS

scripts/build.sh
built=$(date +%s)

export GLOG_logtostderr=1
# shellcheck disable=SC2086
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" ${CTEST_ARGS:-}
echo "test.sh: tests took $(( $(date +%s) - built )) s"
