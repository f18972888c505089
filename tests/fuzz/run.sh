#!/bin/bash
# Coverage-guided fuzzing of every parser of outside input with libFuzzer, under ASan and
# UBSan: builds the targets with clang in build-fuzz/ and runs each for SECONDS (default
# 30) from its seeds (corpus/NAME). An input that crashes one is kept in crashes/NAME,
# which ctest replays in every build from then on; the run then fails.
#   bash tests/fuzz/run.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-30}
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTELLS_BUILD_FUZZ=ON \
  -DTELLS_BUILD_TESTS=OFF -DTELLS_BUILD_BENCH=OFF -DTELLS_SANITIZE=fuzzer-no-link,address,undefined > /dev/null
targets="fuzz_sweep fuzz_map fuzz_job fuzz_result fuzz_auth"
# shellcheck disable=SC2086
cmake --build build-fuzz -j2 --target $targets
failed=0
for t in $targets; do
  work=$(mktemp -d)  # new inputs found this run; the checked-in seeds stay as they are
  mkdir -p "tests/fuzz/crashes/$t"
  log=build-fuzz/$t.log
  if ! "build-fuzz/tests/fuzz/$t" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
      -artifact_prefix="tests/fuzz/crashes/$t/" "$work" "tests/fuzz/corpus/$t" > "$log" 2>&1; then
    echo "fuzz: $t found a crash (kept in tests/fuzz/crashes/$t/):"; tail -30 "$log"; failed=1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo '?')
  echo "fuzz: $t: $runs executions in ${seconds} s, $cov coverage points, $(ls "$work" | wc -l) new inputs"
  rm -rf "$work"
done
exit $failed
