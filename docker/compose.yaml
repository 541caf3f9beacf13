# calibd as a compose service (podman-compose or docker compose), from the repository root:
#   podman build --format docker --isolation chroot --network host -f docker/Dockerfile -t calib .
#   podman-compose -f docker/compose.yaml up -d
# (Build the image first as above: podman-compose 1.0.3 builds without --format docker and
# --isolation chroot, which these machines need. `docker compose up -d --build` builds it.)
#   podman-compose -f docker/compose.yaml exec calibd cat /var/lib/calib/calib.db.admin-token
#   build/client/calibctl --server 127.0.0.1:50051 health
# Uses the default bridge network (network_mode: host fails with podman-compose 1.0.3).
services:
  calibd:
    image: calib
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
