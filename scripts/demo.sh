#!/usr/bin/env bash
# The demo, the whole mission: start calibd on a fresh local database,
# simulate a robot (the built-in hand) with known ground truth, upload its
# sessions through calibctl, calibrate it on the server, print the per-joint
# table and the loop test (manual vs new), score both calibrations against the
# simulator's truth, and write the exported calibration files and the HTML report.
set -euo pipefail
cd "$(dirname "$0")/.."
# Only what the demo runs (calibd, calibctl), without the test-only browser:
# the first result comes after ~1/3 of the full build. scripts/test.sh builds
# the rest.
INSTALL_DEPS_ARGS=--build scripts/build.sh calibd calibctl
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

# The simulator plays the hand: a 2-minute tracking session and two 30 s
# loop-closure sessions with known ground truth (truth.json beside them),
# uploaded through calibctl, which creates the robot from the built-in hand
# with the simulated jig calibration (the "manual" one).
"$CALIBCTL" simulate --out "$WORK/sim" --seed 7 --duration-s 120 --loop-duration-s 30 \
  --loops th-ff,th-mf --upload demo-hand
"$CALIBCTL" session list demo-hand

# The calibration runs on the server (its worker pool, within the core
# budget); calibctl watches it stage by stage and prints the per-joint table
# and the loop test, manual vs new.
echo "== calibrating on the server"
"$CALIBCTL" calibrate demo-hand --id demo \
  --session tracking --session loop-th-ff --session loop-th-mf

# Scored against the simulator's truth (which a real hand does not have).
echo "== manual (jig) and new calibration against the simulator's truth"
"$CALIBCTL" --json calibration show demo-hand/demo >"$WORK/demo-calibration.json"
python3 scripts/compare_to_truth.py "$WORK/demo-calibration.json" "$WORK/sim/robot.json" \
  "$WORK/sim/truth.json"

# The files a lab takes away: Shadow's calibration.yaml for the driver, calib's
# JSON, and the paper's parameter form.
mkdir -p "$WORK/export"
"$CALIBCTL" calibration export demo-hand/demo --format shadow-yaml --out "$WORK/export/calibration.yaml"
"$CALIBCTL" calibration export demo-hand/demo --format json --out "$WORK/export/demo.json"
"$CALIBCTL" calibration export demo-hand/demo --format paper --out "$WORK/export/demo.paper.yaml"
# The report: one self-contained HTML page with the plots (open it in a browser).
"$CALIBCTL" report demo-hand/demo --out "$WORK/export/report.html"
echo "== done; exported files and report.html in $WORK/export; calibd log: $WORK/calibd.log"
