#!/usr/bin/env bash
# The demo: start calibd on a fresh local database, simulate a robot (the
# built-in hand) with known ground truth, upload its sessions through
# calibctl, and print the sessions' stats.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
CALIBD=$BUILD_DIR/server/calibd
CALIBCTL=$BUILD_DIR/client/calibctl
WORK=$(mktemp -d /tmp/calib-demo.XXXXXX)
echo "== demo workspace: $WORK"

# calibd on a free loopback port; it reports the port over a pipe when ready.
"$CALIBD" --db "$WORK/calib.db" --listen 127.0.0.1:0 --port-file "$WORK/port" \
  --models-dir models 2>"$WORK/calibd.log" &
CALIBD_PID=$!
trap 'kill $CALIBD_PID 2>/dev/null || true; wait $CALIBD_PID 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do [[ -s "$WORK/port" ]] && break; sleep 0.1; done
[[ -s "$WORK/port" ]] || { cat "$WORK/calibd.log"; echo "calibd did not start"; exit 1; }
export CALIB_SERVER=127.0.0.1:$(cat "$WORK/port")
export CALIB_TOKEN=$(cat "$WORK/calib.db.admin-token")
echo "== calibd serving on $CALIB_SERVER (admin token in $WORK/calib.db.admin-token)"

# The simulator plays the hand: a 60 s tracking session and two 20 s
# loop-closure sessions with known ground truth (truth.json beside them),
# uploaded through calibctl, which creates the robot from the built-in hand
# with the simulated jig calibration.
"$CALIBCTL" simulate --out "$WORK/sim" --seed 7 --duration-s 60 --loop-duration-s 20 \
  --loops th-ff,th-mf --upload demo-hand
"$CALIBCTL" session list demo-hand
"$CALIBCTL" session show demo-hand/tracking
echo "== done; calibd log: $WORK/calibd.log"
