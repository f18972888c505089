# Shared by the hand-run scripts tests/chaos.sh and tests/full_disk.sh (sourced).

# Stops the processes given, skipping unset ones: never `kill 0`, which would reach the
# whole process group.
stop() { for p in "$@"; do [ -n "$p" ] && kill "$p" 2>/dev/null; done; }

# check NAME GOT WANT: prints ok or FAILED and sets fail=1 on a mismatch.
fail=0
check() { if [ "$2" = "$3" ]; then echo "ok: $1"; else echo "FAILED: $1: $2 (want $3)"; fail=1; fi; }

# wait_done TELLS SWEEP SECONDS: waits (tells watch) until the sweep ends, then prints its
# status line. A watch that ends before the sweep does (a coordinator that has just been
# restarted may not be listening yet: the watch exits 1, as it does for a failed sweep) is
# started again until the time is up.
wait_done() {
  local until=$((SECONDS + $3))
  while [ "$SECONDS" -lt "$until" ]; do
    timeout $((until - SECONDS)) "$1" watch "$2" > /dev/null 2>&1 && break
    case "$("$1" status "$2" 2>/dev/null | head -1)" in
      "" | *": running "* | *": cancelling "*) sleep 0.2 ;;
      *) break ;;
    esac
  done
  "$1" status "$2" 2>/dev/null | head -1
}
