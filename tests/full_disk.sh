#!/bin/bash
# The database's disk fills up mid-sweep, then space comes back: the coordinator must stay
# up, refuse the completions it cannot record (the worker keeps them in its spool), and
# once there is room finish the sweep with every result recorded exactly once and
# PRAGMA integrity_check ok. Needs root (it mounts a 6 MB tmpfs for the database); not
# part of ctest:   sudo bash tests/full_disk.sh [build]   (KEEP=1: the coordinator's log
# is kept as /tmp/full_disk_coordinator.log)
set -u
B=$(cd "${1:-build}" && pwd)
D=$(mktemp -d); M=$D/disk; mkdir -p "$M"
CP=""; WP=""
. "$(dirname "$0")/script_lib.sh"
trap 'stop $CP $WP; wait 2>/dev/null; umount "$M" 2>/dev/null; [ -n "${KEEP:-}" ] && cp "$D/coordinator.log" /tmp/full_disk_coordinator.log; rm -rf "$D"' EXIT
mount -t tmpfs -o size=6m tmpfs "$M" || { echo "full_disk: cannot mount a tmpfs (not root?)"; exit 2; }
printf 'name: full\ngame: nav5x5\nalice:\n  regularizer: action\n  beta: 0.025\n  seeds: 400\n  steps: 2000\n' > "$D/s.yaml"
"$B/server/tells-coordinator" --listen 127.0.0.1:0 --db "$M/c.db" --port-file "$D/port" \
  --heartbeat-ms 300 --lease-ms 2000 > "$D/coordinator.log" 2>&1 &
CP=$!
for _ in $(seq 100); do [ -s "$D/port" ] && break; sleep 0.05; done
export TELLS_COORDINATOR=127.0.0.1:$(cat "$D/port")
"$B/client/tells" submit "$D/s.yaml" > /dev/null || { echo "full_disk: submit failed"; exit 1; }
"$B/worker/tells-worker" --coordinator "$TELLS_COORDINATOR" --slots 2 --name fw --spool "$D/spool" > "$D/worker.log" 2>&1 &
WP=$!
for _ in $(seq 300); do grep -q "disk is full" "$D/coordinator.log" && break; sleep 0.1; done
check "the disk filled and completions were refused" "$(grep -c 'disk is full' "$D/coordinator.log" | awk '{print ($1 > 0)}')" 1
sleep 2
check "the coordinator is up on a full disk" "$(kill -0 $CP 2>/dev/null && echo up)" up
mount -o remount,size=64m "$M"
wait_done "$B/client/tells" full 120
stop $WP; wait $WP 2>/dev/null; stop $CP; wait $CP 2>/dev/null
check "integrity_check" "$(sqlite3 "$M/c.db" 'PRAGMA integrity_check')" ok
check "jobs done" "$(sqlite3 "$M/c.db" 'SELECT count(*) FROM jobs WHERE state = 4')" 400
check "results recorded" "$(sqlite3 "$M/c.db" 'SELECT count(*) FROM results')" 400
exit $fail
