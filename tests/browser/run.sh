#!/bin/bash
# The dashboard in a real browser: a coordinator and a worker with the quick sweeps
# finished and a sweep still running, `tells dashboard`, and Debian's Chromium driven by
# puppeteer-core (dashboard.test.cjs). With SHOTS=DIR, the pages' screenshots land there.
# Exit 2: no Chromium or no npm packages here (skipped; CI has both).
#   bash tests/browser/run.sh [build]
set -u
B=$(cd "${1:-build}" && pwd)
SRC=$(cd "$(dirname "$0")/../.." && pwd)
. "$SRC/tests/script_lib.sh"
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
MODULES=$SRC/client/dashboard/web/node_modules
[ -x "$CHROMIUM" ] || { echo "browser: skipped: no $CHROMIUM (deploy/install-deps.sh installs it)"; exit 2; }
[ -d "$MODULES/puppeteer-core" ] || { echo "browser: skipped: no puppeteer-core (deploy/install-deps.sh)"; exit 2; }
D=$(mktemp -d); CP=""; WP=""; DP=""; AP=""; ADP=""
cleanup() { stop $ADP $AP $DP $WP $CP; wait 2>/dev/null; rm -rf "$D"; }
trap cleanup EXIT
TELLS="$B/client/tells --coordinator"
"$B/server/tells-coordinator" --listen 127.0.0.1:0 --port-file "$D/port" --db "$D/tells.db" > "$D/coordinator.log" 2>&1 &
CP=$!
for _ in $(seq 100); do [ -s "$D/port" ] && break; sleep 0.05; done
A=127.0.0.1:$(cat "$D/port")
"$B/worker/tells-worker" --coordinator "$A" --slots 2 --name w --spool "$D/spool" > "$D/worker.log" 2>&1 &
WP=$!
$TELLS "$A" submit --wait "$SRC/deploy/sweeps/quick.yaml" > "$D/submit.log" || { cat "$D/submit.log"; exit 1; }
$TELLS "$A" results 1 --group-by role,regularizer,beta --format json > "$D/groups-1.json"
$TELLS "$A" policy 1 --format json > "$D/policy-1.json"
$TELLS "$A" submit "$SRC/tests/browser/live.yaml" > /dev/null
"$B/client/tells" --coordinator "$A" dashboard --listen 127.0.0.1:0 > "$D/dashboard.log" 2>&1 &
DP=$!
for _ in $(seq 100); do grep -q serving "$D/dashboard.log" && break; sleep 0.05; done
URL=$(grep -o 'http://[^ ]*' "$D/dashboard.log")
# A second coordinator that checks tokens, and a dashboard of it holding none: the page
# must ask the browser to sign in.
mkdir "$D/auth"
printf 'browser-client-token client tester\n' > "$D/auth/auth.txt"
"$B/server/tells-coordinator" --listen 127.0.0.1:0 --port-file "$D/auth/port" --db "$D/auth/tells.db" \
  --auth-file "$D/auth/auth.txt" > "$D/auth/coordinator.log" 2>&1 &
AP=$!
for _ in $(seq 100); do [ -s "$D/auth/port" ] && break; sleep 0.05; done
"$B/client/tells" --coordinator "127.0.0.1:$(cat "$D/auth/port")" dashboard --listen 127.0.0.1:0 > "$D/auth/dashboard.log" 2>&1 &
ADP=$!
for _ in $(seq 100); do grep -q serving "$D/auth/dashboard.log" && break; sleep 0.05; done
export AUTH_URL=$(grep -o 'http://[^ ]*' "$D/auth/dashboard.log") AUTH_TOKEN=browser-client-token AUTH_COORDINATOR_PID=$AP
NODE_PATH=$MODULES CHROMIUM=$CHROMIUM node "$SRC/tests/browser/dashboard.test.cjs" "$URL" "$D" "${SHOTS:-}" || exit 1
! grep -q browser-client-token "$D/auth/dashboard.log" || { echo "FAILED: the token is in the dashboard's log"; exit 1; }
