#!/usr/bin/env bash
# Installs missing dependencies, builds treemorph (Release, all cores) and
# runs the whole test suite with ctest. Exits non-zero on any failure.
#   scripts/test.sh            # build in ./build and test
#   BUILD_DIR=/tmp/b scripts/test.sh
#   CTEST_ARGS="-R model_io" scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
JOBS=${JOBS:-$(nproc)}
export BUILD_DIR JOBS

scripts/build.sh
built=$(date +%s)

export GLOG_logtostderr=1
# shellcheck disable=SC2086
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" ${CTEST_ARGS:-}
echo "test.sh: tests took $(( $(date +%s) - built )) s"
