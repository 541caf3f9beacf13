#!/usr/bin/env bash
# A calibration job's peak memory and stage times on a real calibd, by
# tracking-session length (issue 12, "memory and growth").
#
# Workload per length: `calibctl simulate --seed 7 --duration-s N` of the
# built-in hand with one 30 s loop session (th-ff), uploaded to a fresh calibd;
# calibd is then restarted, so that its peak RSS (VmHWM) covers the job alone
# (loading from SQLite + the engine), not the upload. Prints per length the
# job's wall time as calibctl saw it, calibd's peak RSS and the stage times.
#
#   bench/job_memory_bench.sh [build-dir] [seconds ...]   (default 120 600 1800)
set -euo pipefail
BUILD_DIR=${1:-build}
shift || true
LENGTHS=("$@")
[[ ${#LENGTHS[@]} -gt 0 ]] || LENGTHS=(120 600 1800)
CALIBD=$BUILD_DIR/server/calibd
CALIBCTL=$BUILD_DIR/client/calibctl
WORK=$(mktemp -d /tmp/calib-jobmem.XXXXXX)
PID=
cleanup() {
  [[ -n "$PID" ]] && kill "$PID" 2>/dev/null && wait "$PID" 2>/dev/null
  rm -rf "$WORK"
}
trap cleanup EXIT

start_calibd() {  # $1 = database
  rm -f "$WORK/port"
  "$CALIBD" --db "$1" --listen 127.0.0.1:0 --port-file "$WORK/port" --models-dir models \
    2>>"$WORK/calibd.log" &
  PID=$!
  for _ in $(seq 1 100); do [[ -s "$WORK/port" ]] && break; sleep 0.1; done
  [[ -s "$WORK/port" ]] || { cat "$WORK/calibd.log"; echo "calibd did not start"; exit 1; }
  export CALIB_SERVER=127.0.0.1:$(cat "$WORK/port")
  export CALIB_TOKEN=$(cat "$1.admin-token")
}
stop_calibd() { kill "$PID"; wait "$PID" 2>/dev/null || true; PID=; }

for n in "${LENGTHS[@]}"; do
  db=$WORK/s$n.db
  start_calibd "$db"
  "$CALIBCTL" simulate --out "$WORK/sim$n" --seed 7 --duration-s "$n" --loop-duration-s 30 \
    --loops th-ff --upload hand >/dev/null
  stop_calibd
  rm -rf "$WORK/sim$n"
  start_calibd "$db"
  t0=$(date +%s.%N)
  "$CALIBCTL" calibrate hand --id cal --session tracking --session loop-th-ff >"$WORK/out$n"
  t1=$(date +%s.%N)
  hwm=$(awk '/VmHWM/ {print $2}' "/proc/$PID/status")
  stop_calibd
  printf '%5d s session: job %.1f s (calibctl wall), calibd peak RSS %d MB\n' "$n" \
    "$(awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}')" $((hwm / 1024))
  grep -E "stage times|clock offset" "$WORK/out$n" | sed 's/^/    /'
  rm -f "$db"*
done
