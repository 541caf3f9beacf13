#!/usr/bin/env bash
# Installs the packages (if missing) and builds calib into build/.
# Used by demo.sh, test.sh, .ci/run and docker/Dockerfile: one build command.
#   scripts/build.sh                 # everything (tests, bench) in build/
#   scripts/build.sh calibd calibctl # only these targets (the Docker image)
#   BUILD_DIR=/tmp/b scripts/build.sh
#   INSTALL_DEPS_ARGS=--build scripts/build.sh calibd  # packages without the test browser
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh ${INSTALL_DEPS_ARGS:-}
BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-2}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=${BUILD_TYPE:-Release} >/dev/null
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$BUILD_DIR" -j"$JOBS" "${targets[@]}"
