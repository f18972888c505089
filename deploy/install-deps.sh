#!/bin/sh
# Installs every Debian (bookworm) package that tells needs to build, test and run.
# Idempotent: packages already present are skipped, apt is only consulted when
# something is missing.  Run as root (or through sudo).
set -eu
export DEBIAN_FRONTEND=noninteractive

# What the build and the programs need.
PKGS="build-essential cmake pkg-config git
libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libabsl-dev libssl-dev
libeigen3-dev libsqlite3-dev sqlite3 libspdlog-dev libfmt-dev
nlohmann-json3-dev libyaml-cpp-dev libcli11-dev
libgtest-dev libgmock-dev libbenchmark-dev gnuplot-nox
libcpp-httplib-dev python3-grpcio python3-protobuf"
# npm installs the dashboard's front-end libraries (below); any Node.js with npm will do.
command -v npm >/dev/null 2>&1 || PKGS="$PKGS nodejs npm"
# What the checks need (formatting, lint, rendering the Kubernetes manifests); the
# container build sets TELLS_DEPS_MINIMAL=1 to skip them.
if [ -z "${TELLS_DEPS_MINIMAL:-}" ]; then
  PKGS="$PKGS clang-format clang-tidy clang"  # clang: libFuzzer, for tests/fuzz/run.sh
  PKGS="$PKGS slurmctld slurmd slurm-client munge"  # a one-node Slurm for tests/slurm.sh
  PKGS="$PKGS chromium python3-pandas"  # the dashboard's browser tests; the Python client's DataFrames
  # Any kubectl with kustomize will do; Debian's is kubernetes-client.
  command -v kubectl >/dev/null 2>&1 || PKGS="$PKGS kubernetes-client"
fi

missing=""
for p in $PKGS; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -n "$missing" ]; then
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO=sudo
  echo "install-deps: installing:$missing"
  $SUDO apt-get update -qq
  # shellcheck disable=SC2086
  $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
else
  echo "install-deps: all packages present"
fi

# The dashboard's front-end libraries (uPlot; puppeteer-core for the browser tests),
# exactly as the lockfile pins them; the build bundles them into `tells`. Skipped when
# the script runs outside a checkout (the container build runs npm itself).
web="$(cd "$(dirname "$0")/.." && pwd)/client/dashboard/web"
if [ -f "$web/package-lock.json" ]; then
  if [ "$web/node_modules/.package-lock.json" -nt "$web/package-lock.json" ]; then
    echo "install-deps: npm packages present"
  else
    echo "install-deps: npm ci in client/dashboard/web"
    omit=""
    [ -n "${TELLS_DEPS_MINIMAL:-}" ] && omit="--omit=dev"
    # shellcheck disable=SC2086
    (cd "$web" && npm ci --no-audit --no-fund --loglevel=error $omit)
  fi
fi
