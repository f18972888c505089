#!/bin/sh
# End-to-end check of deploy/compose.yaml (docs/deploy.md): build, up, submit the
# quick sweep from the host, scale workers 1 -> 3 mid-sweep, wait, check the results
# (and the dashboard's), down, up again (the results are still there), down -v. Exits non-zero on any failure.
#
# On machines without a Docker engine, run deploy/podman-setup.sh first and
# export DOCKER_HOST=unix:///run/podman/podman.sock (the script does that when it finds the socket).
# TELLS_IMAGE=prebuilt makes the image from the programs in build/ (deploy/Dockerfile.prebuilt)
# instead of compiling them in deploy/Dockerfile's build stage, as CI does. Exit 2: no
# container engine answers.
set -eu
cd "$(dirname "$0")/.."
[ -z "${DOCKER_HOST:-}" ] && [ -S /run/podman/podman.sock ] && export DOCKER_HOST=unix:///run/podman/podman.sock
if docker compose version >/dev/null 2>&1; then DC="docker compose"; else DC="docker-compose"; fi
TELLS=${TELLS:-build/client/tells}
[ -x "$TELLS" ] || { echo "compose-smoke: build the client first ($TELLS)"; exit 1; }
docker version >/dev/null 2>&1 || { echo "compose-smoke: no container engine answers (DOCKER_HOST=${DOCKER_HOST:-unset})"; exit 2; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
token=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
wtoken=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
printf '%s client smoke\n%s worker\n' "$token" "$wtoken" > "$work/auth.txt"
printf '%s\n' "$wtoken" > "$work/worker-token.txt"
chmod 644 "$work/auth.txt" "$work/worker-token.txt"
export TELLS_AUTH_FILE="$work/auth.txt" TELLS_WORKER_TOKEN_FILE="$work/worker-token.txt"
export TELLS_PORT=${TELLS_PORT:-17070} TELLS_DASHBOARD_PORT=${TELLS_DASHBOARD_PORT:-18080}
export TELLS_COORDINATOR=127.0.0.1:$TELLS_PORT TELLS_TOKEN=$token
compose() { $DC -p tells -f deploy/compose.yaml "$@"; }
fail() { echo "compose-smoke: FAIL: $*"; compose logs --tail 50 || true; compose down -v || true; exit 1; }

echo "== build and up"
build=--build
if [ "${TELLS_IMAGE:-}" = prebuilt ]; then
  mkdir "$work/image"
  cp build/server/tells-coordinator build/worker/tells-worker build/client/tells "$work/image/"
  docker build -q -f deploy/Dockerfile.prebuilt -t tells:latest "$work/image" >/dev/null || fail "image from build/"
  build=""
fi
compose up -d $build --scale worker=1 || fail "up"
for i in $(seq 1 60); do "$TELLS" list >/dev/null 2>&1 && break; sleep 2; done
"$TELLS" list >/dev/null || fail "coordinator not answering on $TELLS_COORDINATOR"

echo "== submit the quick sweep, scale 1 -> 3 while it runs"
"$TELLS" submit deploy/sweeps/quick.yaml || fail "submit"
sleep 5
compose up -d --no-recreate --scale worker=3 || fail "scale up"
timeout 600 "$TELLS" watch quick-nav || fail "quick-nav did not finish within 10 minutes"
timeout 600 "$TELLS" watch quick-keydoor || fail "quick-keydoor did not finish within 10 minutes"
"$TELLS" workers
[ "$("$TELLS" workers | grep -c alive)" -ge 3 ] || fail "expected 3 live workers"
"$TELLS" results quick-nav --format csv > "$work/before.csv" || fail "results"
[ "$(grep -c ',done,' "$work/before.csv")" -eq 48 ] || fail "expected 48 finished quick-nav jobs"
compose up -d --no-recreate --scale worker=1 || fail "scale down"

echo "== the dashboard: the same results, for the client token only"
board=http://127.0.0.1:$TELLS_DASHBOARD_PORT
for i in $(seq 1 30); do curl -fs "$board/" >/dev/null && break; sleep 1; done
[ "$(curl -s -o /dev/null -w '%{http_code}' "$board/api/v1/sweeps")" = 401 ] || fail "the dashboard answered without a token"
curl -fs -H "Authorization: Bearer $token" "$board/api/v1/sweeps/quick-nav/results?format=csv" > "$work/board.csv" \
  || fail "the dashboard's results"
cmp "$work/before.csv" "$work/board.csv" || fail "the dashboard's results are not the CLI's"

echo "== down and up: the data survives"
compose down || fail "down"
compose up -d --scale worker=1 || fail "up again"
for i in $(seq 1 60); do "$TELLS" list >/dev/null 2>&1 && break; sleep 2; done
"$TELLS" results quick-nav --format csv > "$work/after.csv" || fail "results after restart"
cmp "$work/before.csv" "$work/after.csv" || fail "results changed across down/up"

echo "== down -v"
compose down -v || fail "down -v"
echo "compose-smoke: OK"
