#!/usr/bin/env bash
# The whole test suite: builds (installing packages if needed), runs every
# unit, integration and Python test with ctest, then the container test.
#   scripts/test.sh                     # everything
#   CALIB_SKIP_CONTAINER=1 scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
# Two at a time: the machines have 2 cores and integration tests start servers.
ctest --test-dir "$BUILD_DIR" --output-on-failure -j2
if [[ "${CALIB_SKIP_CONTAINER:-0}" != "1" ]]; then
  tests/container/container_test.sh
fi
