#!/usr/bin/env bash
# Installs every system dependency of treemorph from Debian 12's packages.
# Idempotent: when everything is present it only checks (no apt-get update).
# Needs root (or sudo) only when something is missing.
set -euo pipefail

PACKAGES=(
  # build
  build-essential cmake ninja-build pkg-config git
  # COLMAP 3.8 (the stock binary the pipeline drives) and the sqlite CLI
  colmap sqlite3
  # libraries
  libeigen3-dev libceres-dev libgoogle-glog-dev libgflags-dev
  libopencv-dev libflann-dev libpcl-dev libcgal-dev libsqlite3-dev
  nlohmann-json3-dev libgtest-dev libgmock-dev
  # treemorph import_bag (recording/): ROS1 rosbag storage (reads and writes
  # .bag v2, bz2/lz4 chunks) and the roscpp_core headers it includes
  librosbag-storage-dev libroscpp-core-dev
  # fuzzing and the sanitizer build (scripts/fuzz.sh, scripts/test.sh
  # --sanitize): clang 14 with libFuzzer and the sanitizer runtimes, and
  # llvm-14 for llvm-symbolizer (source lines in reports)
  clang-14 libclang-rt-14-dev llvm-14
  # report plots, report checks and the batch workflow
  python3 python3-numpy python3-matplotlib chromium snakemake
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "install_deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install_deps: done"
