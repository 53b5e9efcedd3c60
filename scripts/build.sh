#!/usr/bin/env bash
# Installs missing dependencies and builds treemorph (Release, all cores).
#   scripts/build.sh                 # build in ./build
#   BUILD_DIR=/tmp/b JOBS=1 scripts/build.sh
#   TARGET=treemorph scripts/build.sh   # the CLI only, without the tests
#   CMAKE_ARGS="-DCMAKE_CXX_COMPILER=clang++-14" scripts/build.sh  # extra
#       configure arguments (used only when BUILD_DIR is configured first)
# Prints the build time. Used by scripts/test.sh and scripts/demo.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
JOBS=${JOBS:-$(nproc)}

start=$(date +%s)
scripts/install_deps.sh

generator=()
if command -v ninja >/dev/null 2>&1; then generator=(-G Ninja); fi
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  # shellcheck disable=SC2086
  cmake -S "$ROOT" -B "$BUILD_DIR" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release \
    ${CMAKE_ARGS:-}
fi
cmake --build "$BUILD_DIR" -j "$JOBS" ${TARGET:+--target "$TARGET"}
echo "build.sh: dependencies and build took $(( $(date +%s) - start )) s"
