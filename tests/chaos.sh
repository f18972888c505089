#!/bin/bash
# A sweep through a coordinator and workers killed with SIGKILL at random moments and
# restarted on the same database file; at the end every job must be done exactly once,
# PRAGMA integrity_check ok, and the results identical to a clean `tells local` run.
# Not part of ctest (it takes a minute or two):   bash tests/chaos.sh [build] [kills]
set -u
B=${1:-build}; KILLS=${2:-10}
B=$(cd "$B" && pwd)
D=$(mktemp -d); CP=""; W1=""; W2=""
. "$(dirname "$0")/script_lib.sh"
trap 'stop $CP $W1 $W2; rm -rf "$D"' EXIT
cat > "$D/s.yaml" <<Y
name: chaos
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.1, -0.1]
  seeds: 8
  steps: 30000
bob:
  per_alice: 2
  steps: 20000
Y
rows() { grep -E '^(job,|[0-9]+,)' "$1" | sort; }
"$B/client/tells" local "$D/s.yaml" --db "$D/ref.db" --group-by '' --format csv > "$D/ref.csv" 2> "$D/ref.err" ||
  { echo "chaos: the clean run failed"; cat "$D/ref.err"; exit 1; }
coordinator() {  # on the given port, or a free one written to the port file
  "$B/server/tells-coordinator" --db "$D/c.db" --heartbeat-ms 300 --lease-ms 2000 "$@" >> "$D/coordinator.log" 2>&1 &
  CP=$!
}
worker() {
  "$B/worker/tells-worker" --coordinator "127.0.0.1:$PORT" --slots 1 --name "w$1" --spool "$D/spool$1" >> "$D/w$1.log" 2>&1 &
  eval "W$1=\$!"
}
coordinator --listen 127.0.0.1:0 --port-file "$D/port"
for _ in $(seq 100); do [ -s "$D/port" ] && break; sleep 0.05; done
PORT=$(cat "$D/port")
export TELLS_COORDINATOR=127.0.0.1:$PORT
"$B/client/tells" submit "$D/s.yaml" > /dev/null || { echo "chaos: submit failed"; exit 1; }
worker 1; worker 2
for k in $(seq "$KILLS"); do
  sleep "$(awk -v s=$RANDOM 'BEGIN { srand(s); printf "%.2f", 0.2 + rand() * 1.5 }')"
  case $((RANDOM % 3)) in
    0) kill -9 $CP; wait $CP 2>/dev/null; echo "kill $k: coordinator"; sleep 0.3
       coordinator --listen "127.0.0.1:$PORT" ;;
    1) kill -9 $W1; wait $W1 2>/dev/null; echo "kill $k: worker 1"; worker 1 ;;
    2) kill -9 $CP $W2; wait $CP $W2 2>/dev/null; echo "kill $k: coordinator and worker 2"; sleep 0.3
       coordinator --listen "127.0.0.1:$PORT"; worker 2 ;;
  esac
done
wait_done "$B/client/tells" chaos 300
"$B/client/tells" results chaos --group-by '' --format csv > "$D/got.csv"
stop $W1 $W2; wait $W1 $W2 2>/dev/null; stop $CP; wait $CP 2>/dev/null
check "integrity_check" "$(sqlite3 "$D/c.db" 'PRAGMA integrity_check')" ok
check "jobs done" "$(sqlite3 "$D/c.db" 'SELECT count(*) FROM jobs WHERE state = 4')" 96
check "results recorded" "$(sqlite3 "$D/c.db" 'SELECT count(*) FROM results')" 96
if diff <(rows "$D/ref.csv") <(rows "$D/got.csv") > "$D/diff.txt"; then
  echo "ok: results identical to the clean run"
else
  echo "FAILED: results differ from the clean run"; head "$D/diff.txt"; fail=1
fi
exit $fail
