# calibd as a compose service (podman-compose or docker compose), from the repository root:
#   podman-compose -f docker/compose.yaml up -d --build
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
    healthcheck:
      test: ["CMD", "calibctl", "--server", "127.0.0.1:50051", "--timeout", "3", "health"]
      interval: 15s
      timeout: 5s
      start_period: 20s
      retries: 3
    # calibd finishes in-flight calls on SIGTERM (--shutdown-grace-s); give it time.
    stop_grace_period: 30s

volumes:
  calib-data:
