#!/usr/bin/env bash
# Runs a container's HEALTHCHECK on a podman host without systemd.
#
# podman schedules health checks with systemd timers. Without systemd (in a container, WSL, a
# minimal VM) `podman run` logs "unable to get systemd connection to add healthchecks" and the
# check never runs: the status stays "starting" forever, although the image's HEALTHCHECK is
# there and passes (podman 4.3; podman issue #19326). Each `podman healthcheck run NAME` runs
# the check once and records its result, as the timer would; this loop does that every
# INTERVAL_S seconds, so `podman ps` and `podman inspect` show healthy or unhealthy.
#
#   docker/podman-healthcheck.sh calibd &        # every 15 s, the image's --interval
#   docker/podman-healthcheck.sh calibd 5 &
#
# Ends when the container no longer exists. With systemd (or docker) it is not needed.
# Exit status: 0 when the container is gone, 2 a usage error.
set -u

if [[ $# -lt 1 || $# -gt 2 || ! ${2:-15} =~ ^[0-9]+$ || ${2:-15} -lt 1 ]]; then
  echo "usage: $0 CONTAINER [INTERVAL_S >= 1, default 15]" >&2
  exit 2
fi
name=$1
interval_s=${2:-15}

while podman container exists "$name"; do
  # A stopped container has no health to check; a restarted one is checked again.
  if [[ $(podman inspect --format '{{.State.Status}}' "$name" 2>/dev/null) == running ]]; then
    podman healthcheck run "$name" >/dev/null 2>&1 || true
  fi
  sleep "$interval_s"
done
