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
libgtest-dev libgmock-dev libbenchmark-dev gnuplot-nox"
# What the checks need (formatting, lint, rendering the Kubernetes manifests); the
# container build sets TELLS_DEPS_MINIMAL=1 to skip them.
if [ -z "${TELLS_DEPS_MINIMAL:-}" ]; then
  PKGS="$PKGS clang-format clang-tidy clang"  # clang: libFuzzer, for tests/fuzz/run.sh
  PKGS="$PKGS slurmctld slurmd slurm-client munge"  # a one-node Slurm for tests/slurm.sh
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
