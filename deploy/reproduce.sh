#!/bin/sh
# Reproduces the paper on this machine: installs the dependencies, builds, runs the sweep
# with `tells local` (coordinator and a worker with a slot per core as child processes, an SQLite
# file in out/), and writes the report (figures and summary) to out/<variant>/.
#   sh deploy/reproduce.sh          # the paper's sweeps (deploy/sweeps/paper.yaml)
#   sh deploy/reproduce.sh quick    # the same shape, small: under a minute
#   sh deploy/reproduce.sh posterior  # the action regulariser against the posterior base policy too
# Rerunning is cheap: finished jobs are reused from out/<variant>.db.
set -eu
cd "$(dirname "$0")/.."
variant=${1:-paper}
[ -f "deploy/sweeps/$variant.yaml" ] || { echo "reproduce: no deploy/sweeps/$variant.yaml"; exit 2; }
sh deploy/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)"
mkdir -p out
start=$(date +%s)
build/client/tells local "deploy/sweeps/$variant.yaml" --db "out/$variant.db" --report "out/$variant"
echo "reproduce: $variant took $(( $(date +%s) - start )) s; report in out/$variant/ (summary.md, fig*.png)"
