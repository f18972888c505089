#!/bin/sh
# Peak resident memory of whole training jobs run by the real worker binary
# (docs/performance.md). Usage: tests/bench/memory.sh [BUILD_DIR]
set -eu
build=${1:-build}
worker="$build/worker/tells-worker"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
peak() { /usr/bin/time -f "%M" "$@" 2>&1 >/dev/null | tail -n 1; }
echo '{"role":"alice","game":"nav5x5","regularizer":"state","beta":-0.025,"seed":1}' > "$dir/nav.json"
echo '{"role":"alice","game":"keydoor","regularizer":"action","beta":-0.25,"seed":1,"steps":250000}' > "$dir/kd.json"
"$worker" once "$dir/nav.json" --out "$dir/nav-result.json"
"$worker" once "$dir/kd.json" --out "$dir/kd-result.json"
echo '{"role":"bob","game":"nav5x5","seed":1,"alice_policy_file":"nav-result.json"}' > "$dir/bob.json"
echo '{"role":"bob","game":"keydoor","seed":1,"alice_policy_file":"kd-result.json"}' > "$dir/bobkd.json"
for job in nav kd bob bobkd; do
  kb=$(peak "$worker" once "$dir/$job.json" --out "$dir/out.json")
  printf '%-6s peak RSS %6.1f MB\n' "$job" "$(echo "$kb / 1024" | bc -l)"
done
