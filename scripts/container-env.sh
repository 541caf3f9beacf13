#!/usr/bin/env bash
# Prepares a Debian 12 machine that has no Docker engine and no reachable image registry to build
# and run calib's image (docker/): installs podman, buildah, runc, debootstrap and podman-compose,
# configures podman for hosts like the build machines, and bootstraps the debian:bookworm base
# image from the Debian archive apt already uses. Safe to run again (each step checks first); needs
# root; about 30 s the first time. tests/container/container_test.sh runs it; docs/packages.md
# ("Containers without a Docker engine") explains the choices.
#
#   scripts/container-env.sh
#   podman build --format docker --isolation chroot --network host -f docker/Dockerfile -t calib .
#   podman run --rm -p 127.0.0.1:50051:50051 --cpus 2 calib
#   podman-compose -f docker/compose.yaml up -d
#
# (--format docker keeps the image's HEALTHCHECK, which the OCI default drops.)
set -euo pipefail
need=(podman buildah runc debootstrap podman-compose)
missing=(); for p in "${need[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -q >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
fi

# These machines have hybrid cgroups and refuse setrlimit inside containers: runc with cgroupfs and no
# default ulimits works (crun and the systemd cgroup manager do not).
conf=/etc/containers/containers.conf
if ! grep -q 'calib: container-env' "$conf" 2>/dev/null; then
  mkdir -p /etc/containers
  cat >"$conf" <<'CONF'
# calib: container-env.sh
[containers]
default_ulimits = []
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
CONF
fi

# The base image: a minimal Debian 12 from the Debian archive this machine's apt already uses.
if ! podman image exists docker.io/library/debian:bookworm; then
  mirror=$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)
  [ -n "$mirror" ] || mirror=$(awk '/^deb / {print $2; exit}' /etc/apt/sources.list)
  root=$(mktemp -d)
  debootstrap --variant=minbase bookworm "$root" "$mirror" >/dev/null
  tar -C "$root" -c . | podman import -q - docker.io/library/debian:bookworm >/dev/null
  rm -rf "$root"
fi
echo "container-env: podman $(podman --version | awk '{print $3}'), base image debian:bookworm ready"
