#!/usr/bin/env bash
# Simulator benchmark: the 10-minute reference session (600 s tracking at
# 480 Hz mocap / 1 kHz sensors, 25 markers, 24 joints) plus its four 60 s
# loop-closure sessions, with the simulator's defaults and a fixed seed.
# Prints wall time, peak memory and size on disk.
#   bench/simulate_bench.sh [build-dir]
set -euo pipefail
BUILD_DIR=${1:-build}
OUT=$(mktemp -d /tmp/calib-simbench.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
echo "workload: calibctl simulate --seed 1 (600 s tracking + 4 x 60 s loop closure, defaults)"
/usr/bin/time -f "wall %e s, peak RSS %M KB" "$BUILD_DIR/client/calibctl" simulate --out "$OUT" --seed 1
echo "on disk: $(du -sh "$OUT" | cut -f1) in $(ls "$OUT" | wc -l) files"
