#!/usr/bin/env bash
# Container test: builds the calib image (docker/Dockerfile), runs it as users would
# (--cpus 2, a named volume, a published loopback port) and drives it from the host:
#   health (the container's own HEALTHCHECK status) -> admin token via `calibd token print`
#   -> robot + session + upload through the published port -> podman restart -> health ->
#   the session reads back unchanged,
# and checks the image metadata and calibd's cgroup-capped core budget.
#
#   tests/container/container_test.sh             # from anywhere; run by scripts/test.sh
#   CALIBCTL=/path/to/calibctl tests/container/container_test.sh
#   CALIB_IMAGE=calib-dev tests/container/container_test.sh
#
# Runs scripts/container-env.sh first (it installs and configures podman and bootstraps the
# debian:bookworm base image; docs/packages.md). That script is part of the repository: if it
# is missing the test FAILS. Only when podman cannot be set up on this machine (or does not
# work once installed) does the test print SKIP and exit 0.
# The host calibctl is build/client/calibctl (scripts/build.sh); when it is missing the
# test uses the calibctl copied out of the image (same Debian 12, same libraries).
# Exit status: 0 all checks passed (or skipped), 1 a check failed (or the set-up script is missing).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/../.."
ROOT=$PWD
ENV_SCRIPT=$ROOT/scripts/container-env.sh
IMAGE=${CALIB_IMAGE:-calib}
CPUS=2
# The timeouts are generous: the machines are shared and the first start creates the db.
HEALTH_TIMEOUT_S=${CALIB_HEALTH_TIMEOUT_S:-90}
TAG="calib-ctest-$$-$RANDOM"
NAME=$TAG
VOLUME=$TAG-data
WORK=$(mktemp -d "${TMPDIR:-/tmp}/calib-container-test.XXXXXX")

passed=0
failed=0
container_started=0
volume_created=0
health_loop_pid=
declare -a timings=()

log() { echo "container_test: $*"; }
pass() { passed=$((passed + 1)); log "PASS $*"; }
fail() { failed=$((failed + 1)); log "FAIL $*"; }

summary() {
  log "timings: ${timings[*]:-none} total=${SECONDS}s"
  echo "container_test: $passed passed, $failed failed"
}

# A check that the rest depends on failed: dump what helps and stop.
fatal() {
  fail "$*"
  if ((container_started)); then
    log "last 40 lines of the calibd log:"
    podman logs --tail 40 "$NAME" 2>&1 | sed 's/^/  | /' || true
  fi
  summary
  exit 1
}

cleanup() {
  local rc=$?
  set +e
  if [[ -n "$health_loop_pid" ]]; then kill "$health_loop_pid" 2>/dev/null; fi
  if ((container_started)); then podman rm -f -t 0 "$NAME" >/dev/null 2>&1; fi
  if ((volume_created)); then podman volume rm -f "$VOLUME" >/dev/null 2>&1; fi
  rm -rf "$WORK"
  exit "$rc"
}
trap cleanup EXIT

phase_start=0
phase() { phase_name=$1; phase_start=$SECONDS; log "--- $phase_name"; }
phase_end() {
  local s=$((SECONDS - phase_start))
  timings+=("$phase_name=${s}s")
  log "--- $phase_name took ${s}s"
}

skip() {
  log "SKIP: $*"
  echo "container_test: 0 passed, 0 failed (skipped)"
  exit 0
}

# ---------------------------------------------------------------- setup
phase setup
if [[ ! -f "$ENV_SCRIPT" ]]; then
  fatal "$ENV_SCRIPT not found: it is part of the repository"
fi
if ! bash "$ENV_SCRIPT" >"$WORK/container-env.log" 2>&1; then
  sed 's/^/  | /' "$WORK/container-env.log" | tail -20
  skip "container-env.sh could not set up podman on this machine (log above)"
fi
tail -1 "$WORK/container-env.log"
if ! podman info >/dev/null 2>&1; then skip "podman is installed but does not work here"; fi
# The host's calibctl settings must not leak in (a CA cert would switch to TLS).
unset CALIB_SERVER CALIB_TOKEN CALIB_TOKEN_FILE CALIB_CA_CERT CALIB_CONFIG
phase_end

# ---------------------------------------------------------------- image build
phase image-build
if podman build --format docker --isolation chroot --network host \
    -f docker/Dockerfile -t "$IMAGE" . >"$WORK/build.log" 2>&1; then
  pass "image $IMAGE built"
else
  tail -40 "$WORK/build.log" | sed 's/^/  | /'
  fatal "podman build failed (last 40 lines above)"
fi
size=$(podman image inspect --format '{{.Size}}' "$IMAGE")
log "image $IMAGE: $((size / 1000000)) MB"
phase_end

# Image metadata: non-root user, the health check kept (needs --format docker), the volume.
user=$(podman image inspect --format '{{.Config.User}}' "$IMAGE")
health=$(podman image inspect --format '{{json .HealthCheck}}' "$IMAGE")
volumes=$(podman image inspect --format '{{json .Config.Volumes}}' "$IMAGE")
if [[ "$user" == calib && "$health" == *"calibctl"*"health"* && "$volumes" == *"/var/lib/calib"* ]]; then
  pass "image runs as user calib, has the calibctl HEALTHCHECK and VOLUME /var/lib/calib"
else
  fail "image metadata: User='$user' Healthcheck=$health Volumes=$volumes"
fi

# The host's calibctl, or the image's.
CALIBCTL=${CALIBCTL:-$ROOT/build/client/calibctl}
if [[ ! -x "$CALIBCTL" ]]; then
  log "no host calibctl at $CALIBCTL; using the one from the image"
  id=$(podman create "$IMAGE")
  podman cp "$id:/usr/local/bin/calibctl" "$WORK/calibctl" >/dev/null
  podman rm "$id" >/dev/null
  CALIBCTL=$WORK/calibctl
fi
ctl() { timeout 60 "$CALIBCTL" --server "127.0.0.1:$PORT" "$@"; }

# ---------------------------------------------------------------- start
phase start
podman volume create "$VOLUME" >/dev/null
volume_created=1
# 127.0.0.1::50051: podman picks a free loopback port (no race with other tests).
# (stderr to a file: without systemd podman complains that it cannot add a healthcheck
# timer, and the check never runs; docker/podman-healthcheck.sh then runs it, as users do.)
if ! podman run -d --name "$NAME" --cpus "$CPUS" -p 127.0.0.1::50051 \
    -v "$VOLUME:/var/lib/calib" "$IMAGE" >/dev/null 2>"$WORK/podman.err"; then
  sed 's/^/  | /' "$WORK/podman.err"
  fatal "podman run failed"
fi
container_started=1
if grep -q 'systemd connection' "$WORK/podman.err"; then
  log "no systemd: the HEALTHCHECK runs from docker/podman-healthcheck.sh"
  "$ROOT/docker/podman-healthcheck.sh" "$NAME" 1 &
  health_loop_pid=$!
fi

published_port() {
  podman port "$NAME" 50051/tcp | head -1 | sed 's/.*://'
}

# Waits until the container's own HEALTHCHECK status is healthy (podman's systemd timer or
# docker/podman-healthcheck.sh ran it) and calibctl health from the host reports SERVING,
# bounded by HEALTH_TIMEOUT_S; fails fast when the container exits.
wait_healthy() {
  local deadline=$((SECONDS + HEALTH_TIMEOUT_S)) state
  while ((SECONDS < deadline)); do
    state=$(podman inspect --format '{{.State.Status}}' "$NAME" 2>/dev/null || echo gone)
    if [[ "$state" != running ]]; then
      log "container is $state"
      return 1
    fi
    PORT=$(published_port)
    if [[ $(podman inspect --format '{{.State.Health.Status}}' "$NAME") == healthy ]] &&
        timeout 10 "$CALIBCTL" --server "127.0.0.1:$PORT" --timeout 3 health >/dev/null 2>&1; then
      return 0
    fi
    sleep 1
  done
  log "not healthy within ${HEALTH_TIMEOUT_S}s"
  return 1
}

t0=$SECONDS
if wait_healthy; then
  pass "healthy after start ($((SECONDS - t0))s; the container's health status and host calibctl health on 127.0.0.1:$PORT)"
else
  fatal "calibd did not become healthy after start"
fi
phase_end

# ---------------------------------------------------------------- admin token, core budget
# The admin token calibd wrote on first start, as the README reads it: `calibd token print`,
# nothing but the token on stdout (no CR, no tool output). The file must be 0600, owned by calib.
if TOKEN=$(podman exec "$NAME" calibd token print --db /var/lib/calib/calib.db) &&
    [[ "$TOKEN" =~ ^calib_[0-9a-f]{40}$ ]]; then
  pass "calibd token print gives exactly the admin token"
  mode=$(podman exec "$NAME" stat -c '%a %U' /var/lib/calib/calib.db.admin-token)
  if [[ "$mode" == "600 calib" ]]; then
    pass "admin token read from the volume (mode $mode)"
  else
    fail "admin token file is '$mode', expected '600 calib'"
  fi
else
  fatal "calibd token print did not print the admin token alone: '$(printf %q "${TOKEN:-}")'"
fi

# calibd caps its core budget by the container's CPU quota (--cpus 2 -> cgroup quota 2).
budget=$(podman logs "$NAME" 2>&1 | grep -m1 'core budget:' || true)
log "calibd: ${budget:-<no core budget line>}"
if [[ "$budget" == *"cgroup quota $CPUS"* && "$budget" == *"-> $CPUS cores"* ]]; then
  pass "core budget follows the --cpus $CPUS quota"
else
  fail "core budget line does not show cgroup quota $CPUS -> $CPUS cores: '${budget}'"
fi

# ---------------------------------------------------------------- upload
phase upload
MOCAP_FRAMES=120
SENSOR_SAMPLES=250
python3 - "$ROOT/models/shadow_hand/robot.json" "$WORK" "$MOCAP_FRAMES" "$SENSOR_SAMPLES" <<'PY'
import json, math, sys
config, out, frames, samples = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
with open(config) as f:
    robot = json.load(f)
markers = [m["id"] for m in robot["markers"]]
joints = [s["joint"] for s in robot["sensors"]]
# Mocap: 120 Hz, millimetres; marker 0 hidden in every 10th frame.
with open(f"{out}/mocap.csv", "w") as f:
    f.write("timestamp_s," + ",".join(f"{m}.{a}" for m in markers for a in "xyz") + "\n")
    for i in range(frames):
        t = i / 120.0
        cells = [f"{t:.6f}"]
        for k in range(len(markers)):
            if k == 0 and i % 10 == 0:
                cells += ["", "", ""]
            else:
                cells += [f"{100 + 20 * k + 5 * a + 10 * math.sin(t + k):.3f}" for a in range(3)]
        f.write(",".join(cells) + "\n")
# Sensors: 250 Hz raw counts, 8 ms after the mocap clock.
with open(f"{out}/sensors.csv", "w") as f:
    f.write("timestamp_s," + ",".join(joints) + "\n")
    for i in range(samples):
        t = 0.008 + i / 250.0
        raw = [round(2048 + 1000 * math.sin(0.5 * t + j)) for j in range(len(joints))]
        f.write(f"{t:.6f}," + ",".join(map(str, raw)) + "\n")
print(f"wrote {frames} mocap frames x {len(markers)} markers, {samples} samples x {len(joints)} joints")
PY

ROBOT=hand-ctest
SESSION=s1
if ctl --token "$TOKEN" robot create "$ROBOT" --builtin shadow_hand >"$WORK/out" 2>&1 &&
    ctl --token "$TOKEN" session create "$ROBOT" "$SESSION" --kind tracking >>"$WORK/out" 2>&1 &&
    ctl --token "$TOKEN" upload "$ROBOT/$SESSION" --mocap "$WORK/mocap.csv" \
      --sensors "$WORK/sensors.csv" >>"$WORK/out" 2>&1; then
  pass "robot, session and upload through 127.0.0.1:$PORT"
else
  sed 's/^/  | /' "$WORK/out"
  fatal "robot create / session create / upload failed (output above)"
fi

# Prints "<mocap frames> <sensor samples>" of the session (proto JSON: int64 are strings,
# zero values are omitted).
session_counts() {
  ctl --token "$TOKEN" session show "$ROBOT/$SESSION" --json >"$WORK/show.json" 2>"$WORK/show.err" ||
    { cat "$WORK/show.err" >&2; return 1; }
  python3 - "$WORK/show.json" <<'PY'
import json, sys
stats = json.load(open(sys.argv[1])).get("stats", {})
print(int(stats.get("mocap", {}).get("count", 0)), int(stats.get("sensors", {}).get("count", 0)))
PY
}

expected="$MOCAP_FRAMES $SENSOR_SAMPLES"
if counts=$(session_counts) && [[ "$counts" == "$expected" ]]; then
  pass "session show: $MOCAP_FRAMES mocap frames, $SENSOR_SAMPLES sensor samples"
else
  fail "session show before restart: got '${counts:-error}', expected '$expected'"
fi
phase_end

# ---------------------------------------------------------------- restart
phase restart
# -t 30: calibd's SIGTERM grace for in-flight calls is 10 s; do not SIGKILL before it.
podman restart -t 30 "$NAME" >/dev/null 2>>"$WORK/podman.err" ||
  { sed 's/^/  | /' "$WORK/podman.err"; fatal "podman restart failed"; }
t0=$SECONDS
if wait_healthy; then
  pass "healthy after podman restart ($((SECONDS - t0))s, port $PORT)"
else
  fatal "calibd did not become healthy after podman restart"
fi
# The first run must have shut down on SIGTERM, not been killed.
if podman logs "$NAME" 2>&1 | grep -q 'received SIGTERM'; then
  log "calibd logged 'received SIGTERM' on restart (clean shutdown)"
fi
if counts=$(session_counts) && [[ "$counts" == "$expected" ]]; then
  pass "session persisted across restart: $counts"
else
  fail "session show after restart: got '${counts:-error}', expected '$expected'"
fi
# The same admin token still works and no new one was written.
token_after=$(podman exec "$NAME" calibd token print --db /var/lib/calib/calib.db)
if [[ "$token_after" == "$TOKEN" ]]; then
  pass "admin token unchanged across restart"
else
  fail "admin token changed across restart"
fi
phase_end

# ---------------------------------------------------------------- teardown
phase teardown
podman rm -f -t 30 "$NAME" >/dev/null 2>&1 && container_started=0
podman volume rm -f "$VOLUME" >/dev/null && volume_created=0
if ! podman volume exists "$VOLUME" && ! podman container exists "$NAME"; then
  pass "container and volume removed"
else
  fail "container $NAME or volume $VOLUME left behind"
fi
phase_end

summary
((failed == 0))
