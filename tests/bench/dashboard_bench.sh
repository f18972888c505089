#!/bin/bash
# The dashboard's figures (docs/performance.md): how long the results API takes for a
# sweep of 10,000 jobs, how long a sweep page of 1,000 jobs takes to draw completely in
# headless Chromium (tables, claims, every chart), and the dashboard's peak memory.
#   bash tests/bench/dashboard_bench.sh [build]
set -u
B=$(cd "${1:-build}" && pwd)
SRC=$(cd "$(dirname "$0")/../.." && pwd)
. "$SRC/tests/script_lib.sh"
D=$(mktemp -d); CP=""; WP=""; DP=""
cleanup() { stop $DP $WP $CP; wait 2>/dev/null; rm -rf "$D"; }
trap cleanup EXIT
"$B/server/tells-coordinator" --listen 127.0.0.1:0 --port-file "$D/port" --db "$D/tells.db" > "$D/coordinator.log" 2>&1 &
CP=$!
for _ in $(seq 100); do [ -s "$D/port" ] && break; sleep 0.05; done
A=127.0.0.1:$(cat "$D/port")
"$B/worker/tells-worker" --coordinator "$A" --slots 2 --spool "$D/spool" > "$D/worker.log" 2>&1 &
WP=$!
start=$SECONDS
for sweep in dashboard-1000 dashboard-10000; do
  "$B/client/tells" --coordinator "$A" submit --wait "$SRC/tests/bench/$sweep.yaml" > "$D/$sweep.log" \
    || { tail -3 "$D/$sweep.log"; exit 1; }
done
echo "sweeps trained in $((SECONDS - start)) s"
"$B/client/tells" --coordinator "$A" dashboard --listen 127.0.0.1:0 > "$D/dashboard.log" 2>&1 &
DP=$!
for _ in $(seq 100); do grep -q serving "$D/dashboard.log" && break; sleep 0.05; done
URL=$(grep -o 'http://[^ ]*' "$D/dashboard.log")

# The results API over 10,000 jobs: per job, and grouped; five calls each.
for query in "" "?group_by=auto"; do
  times=$(for _ in 1 2 3 4 5; do curl -s -o "$D/out.json" -w '%{time_total}\n' "${URL}api/v1/sweeps/2/results$query"; done | sort -n)
  rows=$(python3 -c "import json; print(len(json.load(open('$D/out.json'))))")
  echo "results API, 10,000 jobs${query:+ ($query)}: median $(echo "$times" | sed -n 3p) s, max $(echo "$times" | tail -1) s ($rows rows, $(stat -c %s "$D/out.json") bytes)"
done

# The same through the CLI, whose code the API shares.
TIMEFORMAT=%R
cli=$(for _ in 1 2 3 4 5; do { time "$B/client/tells" --coordinator "$A" results 2 --format json > /dev/null; } 2>&1; done | sort -n | sed -n 3p)
echo "tells results, 10,000 jobs, as JSON: median $cli s"

# The sweep page of 1,000 jobs, drawn completely: three loads, each in a fresh tab.
NODE_PATH=$SRC/client/dashboard/web/node_modules node "$SRC/tests/bench/dashboard_page.cjs" "$URL"
echo "dashboard: peak resident $(awk '/VmHWM/ {printf "%.1f MB", $2 / 1024}' /proc/$DP/status), now $(awk '/VmRSS/ {printf "%.1f MB", $2 / 1024}' /proc/$DP/status)"
