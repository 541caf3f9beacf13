# calib: calibd (the gRPC server) and calibctl (the CLI) on Debian 12.
#
# Build from the repository root (the context must be the repo, the file is here):
#   podman build --format docker --isolation chroot --network host -f docker/Dockerfile -t calib .
#   (docker build -f docker/Dockerfile -t calib . works the same way)
# `--format docker` matters with podman: the OCI format drops HEALTHCHECK.
# Files excluded from the context: docker/Dockerfile.dockerignore (podman, buildah and
# BuildKit all read <Dockerfile>.dockerignore next to the Dockerfile).
#
# Run:
#   podman run -d --name calibd -p 127.0.0.1:50051:50051 --cpus 2 -v calib-data:/var/lib/calib calib
#   TOKEN=$(podman exec calibd calibd token print --db /var/lib/calib/calib.db)  # the admin token
#   docker/podman-healthcheck.sh calibd &   # podman without systemd only: runs the HEALTHCHECK
# Extra arguments replace CMD (`--cores 2`) and are appended to the ENTRYPOINT flags, e.g.
#   podman run ... calib --cores 4 --max-batch-bytes 8388608

########################################################################################
# Stage 1: build. Everything the compiler needs; discarded after the binaries are copied.
########################################################################################
FROM debian:bookworm AS build

# The package list alone first, so the (slow) package install is its own layer and is
# reused from the cache when only source files change.
WORKDIR /src
COPY scripts/install-deps.sh scripts/install-deps.sh
# Build + test packages from the project's one package list (CMakeLists.txt also finds
# GTest and Python, so the test packages are needed to configure at all), without the
# browser only the report test uses. The downloaded
# .debs and apt lists are dropped: this stage is thrown away, but a smaller cached layer
# is quicker to store and reuse.
RUN scripts/install-deps.sh --build && apt-get clean && rm -rf /var/lib/apt/lists/*

# The sources (build/, .git/ and friends are excluded by Dockerfile.dockerignore, so a
# host build directory never leaks a foreign CMakeCache.txt into the image).
COPY . .

# The same build command as CI and the README (scripts/build.sh: Release, Ninja), limited
# to the two shipped binaries (tests and benchmarks are ~40% of the compile time), two
# jobs because the build machines have two cores shared with other work. install-deps.sh
# inside it finds everything already installed and does nothing.
RUN BUILD_DIR=/src/build JOBS=2 INSTALL_DEPS_ARGS=--build scripts/build.sh calibd calibctl \
 && strip --strip-unneeded /src/build/server/calibd /src/build/client/calibctl

########################################################################################
# Stage 2: runtime. Only the shared libraries the binaries need, the binaries and the
# built-in robot models.
########################################################################################
FROM debian:bookworm

# No documentation, man pages or translations from the packages installed below (the
# image only runs two binaries); the copyright files stay.
RUN printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
      'path-exclude /usr/share/man/*' 'path-exclude /usr/share/locale/*' \
      'path-exclude /usr/share/info/*' >/etc/dpkg/dpkg.cfg.d/01-calib-slim

# The runtime packages from the same list (scripts/install-deps.sh --runtime). The
# downloaded .debs, apt's package caches and lists (about 100 MB) go in the same layer:
# nothing in the image runs apt again.
COPY scripts/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh --runtime && apt-get clean \
 && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh

COPY --from=build /src/build/server/calibd /src/build/client/calibctl /usr/local/bin/
# The built-in models (calibd's compiled-in default points into the build tree, which
# does not exist here, so ENTRYPOINT passes --models-dir).
COPY --from=build /src/models /usr/share/calib/models

# Fail the image build, naming the library, when the runtime package list misses a shared
# library the binaries link against (instead of a container that dies on start).
RUN missing=$(ldd /usr/local/bin/calibd /usr/local/bin/calibctl | grep 'not found' | sort -u); \
    if [ -n "$missing" ]; then \
      echo "runtime image lacks shared libraries (add their packages to RUNTIME_PACKAGES in scripts/install-deps.sh):"; \
      echo "$missing"; exit 1; \
    fi; \
    calibd --help >/dev/null && calibctl --help >/dev/null

# A fixed non-root user: calibd needs no privileges, and the fixed uid keeps volume
# ownership stable across image rebuilds. /var/lib/calib is created owned by it before
# VOLUME, so a new named volume is initialised with that ownership.
RUN groupadd --system --gid 10001 calib \
 && useradd --system --uid 10001 --gid calib --home-dir /var/lib/calib --no-create-home \
      --shell /usr/sbin/nologin calib \
 && install -d -o calib -g calib -m 0750 /var/lib/calib
# The database, its WAL and the admin token file live here; keep it on a volume so data
# survives container replacement.
VOLUME /var/lib/calib
USER calib
WORKDIR /var/lib/calib

# gRPC (plaintext unless --tls-cert/--tls-key are given).
EXPOSE 50051

# grpc.health.v1 Check from inside the container: exit 0 iff SERVING, no token needed.
# start-period covers the first start (database creation, model loading). podman keeps it only
# with --format docker, and runs it from systemd timers: without systemd, from
# docker/podman-healthcheck.sh (otherwise the status stays "starting").
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
  CMD ["calibctl", "--server", "127.0.0.1:50051", "--timeout", "3", "health"]

# calibd handles SIGTERM itself (graceful shutdown with --shutdown-grace-s), so it can be
# PID 1 directly; it starts no child processes that would need reaping.
STOPSIGNAL SIGTERM
# The fixed flags: listen on all interfaces inside the container's network namespace
# (publish the port to loopback on the host, or give --tls-cert/--tls-key: plaintext on
# 0.0.0.0 is refused without --allow-insecure-remote).
ENTRYPOINT ["calibd", "--db", "/var/lib/calib/calib.db", "--listen", "0.0.0.0:50051", \
            "--allow-insecure-remote", "--models-dir", "/usr/share/calib/models"]
# The overridable flags. calibd caps --cores by the container's CPU quota anyway
# (--cpus N), and logs the result ("core budget: ...").
CMD ["--cores", "2"]
