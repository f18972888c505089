# tells on one machine: a coordinator with its SQLite file on a named volume, and workers
# that scale with `--scale worker=N`. See the README ("Containers").
#   docker compose -f deploy/compose.yaml up -d --build
# Tokens: deploy/auth.txt (copy deploy/auth.example.txt); the client token from the
# host is given with TELLS_TOKEN, the workers read theirs from the same file.

services:
  coordinator:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: tells:latest
    init: true
    command: ["tells-coordinator", "--listen", "0.0.0.0:7070", "--db", "/data/tells.db",
              "--auth-file", "/run/tells/auth.txt", "--heartbeat-ms", "2000", "--lease-ms", "20000"]
    volumes:
      - tells-data:/data
      - ${TELLS_AUTH_FILE:-./auth.txt}:/run/tells/auth.txt:ro
    ports:
      - "127.0.0.1:${TELLS_PORT:-7070}:7070"
    healthcheck:
      # Any answer from the coordinator, even "missing token", means it is serving.
      test: ["CMD-SHELL", "tells --coordinator 127.0.0.1:7070 --timeout 3 list 2>&1 | grep -qv unreachable"]
      interval: 5s
      timeout: 5s
      retries: 20
      start_period: 5s

  worker:
    image: tells:latest
    init: true
    depends_on:
      coordinator:
        condition: service_healthy
    # Each worker hands its jobs back on SIGTERM (scale down, `down`), well within the grace period.
    stop_grace_period: 30s
    command: ["sh", "-c", "exec tells-worker --coordinator coordinator:7070 --slots ${TELLS_WORKER_SLOTS:-1} --name $$(hostname) --auth-file /run/tells/worker-token --spool /spool"]
    volumes:
      - ${TELLS_WORKER_TOKEN_FILE:-./worker-token.txt}:/run/tells/worker-token:ro

  # The web dashboard, on the host's loopback: sign in with a client token of auth.txt.
  dashboard:
    image: tells:latest
    init: true
    depends_on:
      coordinator:
        condition: service_healthy
    command: ["tells", "--coordinator", "coordinator:7070", "dashboard", "--listen", "0.0.0.0:8080"]
    ports:
      - "127.0.0.1:${TELLS_DASHBOARD_PORT:-8080}:8080"

volumes:
  tells-data:
