# calibd as a compose service (podman-compose or docker compose), from the repository root:
#   podman build --format docker --isolation chroot --network host -f docker/Dockerfile -t calib .
#   podman-compose -f docker/compose.yaml up -d
# (Build the image first as above: podman-compose 1.0.3 builds without --format docker and
# --isolation chroot, which these machines need. `docker compose up -d --build` builds it.)
# The admin token, exactly (the container is named calibd, see container_name below):
#   TOKEN=$(podman exec calibd calibd token print --db /var/lib/calib/calib.db)
#   TOKEN=$(docker compose -f docker/compose.yaml exec -T calibd calibd token print --db /var/lib/calib/calib.db)
# Not `podman-compose exec`: podman-compose 1.0.3 prints its own lines ("using podman version",
# "exit code: 0") on the same stdout, and without -T the terminal adds a CR to the line.
#   build/client/calibctl --server 127.0.0.1:50051 --token "$TOKEN" robot list
#   build/client/calibctl --server 127.0.0.1:50051 health
# Health under podman without systemd: podman runs the healthcheck below from systemd timers, so
# without systemd it never runs and the status stays "starting"; run it from the host with
#   docker/podman-healthcheck.sh calibd &
# Uses the default bridge network (network_mode: host fails with podman-compose 1.0.3).
services:
  calibd:
    image: calib
    # A fixed name, so that `podman exec calibd ...` works without the compose tool (whose
    # default name depends on the project directory, e.g. docker_calibd_1).
    container_name: calibd
    build:
      context: ..
      dockerfile: docker/Dockerfile
    # Two cores' CPU quota; calibd caps its --cores budget by it (see "core budget:" in the log).
    cpus: 2
    # Extra flags replace the image's CMD; the ENTRYPOINT flags (--db, --listen,
    # --allow-insecure-remote, --models-dir) stay.
    command: ["--cores", "2"]
    ports:
      # Plaintext gRPC: published on the host's loopback only.
      - "127.0.0.1:50051:50051"
    volumes:
      # The SQLite database and the admin token file.
      - calib-data:/var/lib/calib
    restart: unless-stopped
    # The same check as the image's HEALTHCHECK (grpc.health.v1, exit 0 iff SERVING).
    # CMD-SHELL, not ["CMD", ...]: podman-compose 1.0.3 joins a CMD list into one word.
    healthcheck:
      test: ["CMD-SHELL", "calibctl --server 127.0.0.1:50051 --timeout 3 health"]
      interval: 15s
      timeout: 5s
      start_period: 20s
      retries: 3
    # calibd finishes in-flight calls on SIGTERM (--shutdown-grace-s, 10 s); give it time
    # (docker compose; podman-compose 1.0.3 ignores this and uses podman's 10 s).
    stop_grace_period: 30s

volumes:
  calib-data:
