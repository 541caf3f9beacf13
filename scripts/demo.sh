#!/usr/bin/env bash
# The demo: start calibd on a fresh local database, create a robot from the
# built-in hand, create a session, upload a generated session, print its stats.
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

# A 60-second generated session for the built-in hand (480 Hz mocap, 1 kHz sensors).
python3 scripts/make_demo_session.py --config models/shadow_hand/robot.json \
  --seconds 60 --out "$WORK"

"$CALIBCTL" robot create demo-hand --builtin shadow_hand --display-name "Demo hand"
"$CALIBCTL" session create demo-hand track-1 --kind tracking --description "generated demo"
"$CALIBCTL" upload demo-hand/track-1 --mocap "$WORK/mocap.csv" --sensors "$WORK/sensors.csv" --seal
"$CALIBCTL" session show demo-hand/track-1
echo "== done; calibd log: $WORK/calibd.log"
