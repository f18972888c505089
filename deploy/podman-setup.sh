#!/bin/sh
# Lets docker-compose run tells on a Debian bookworm machine that has no Docker engine:
# podman answers the Docker API on a Unix socket. Without a reachable image registry,
# the base image the Dockerfile starts from (debian:bookworm-slim) is made here with
# debootstrap from the machine's own Debian mirror. Safe to run again.
#
#   sudo sh deploy/podman-setup.sh
#   export DOCKER_HOST=unix:///run/podman/podman.sock
#   sh deploy/compose-smoke.sh            # or: docker-compose -f deploy/compose.yaml up -d --build
#
# podman 4.3 without systemd schedules no healthchecks, and compose's
# `condition: service_healthy` would wait for ever: a loop started here runs them.
set -eu
export DEBIAN_FRONTEND=noninteractive
socket=/run/podman/podman.sock

need=""
for tool in podman docker-compose debootstrap; do
  command -v "$tool" >/dev/null 2>&1 || need="$need $tool"
done
# Containers find each other by service name through CNI's dnsname plugin.
[ -x /usr/lib/cni/dnsname ] || need="$need dnsname"
if [ -n "$need" ]; then
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends podman docker-compose runc debootstrap catatonit \
    uidmap slirp4netns fuse-overlayfs golang-github-containernetworking-plugin-dnsname >/dev/null
fi

# runc and cgroupfs: what works in a container or VM without systemd; the limits are the
# host's, which podman refuses to raise.
mkdir -p /etc/containers /run/podman
cat > /etc/containers/containers.conf <<'CONF'
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"
CONF

if ! podman image exists debian:bookworm-slim; then
  mirror=$(awk '/^URIs:/ && !/security/ {print $2; exit}' /etc/apt/sources.list.d/*.sources 2>/dev/null || true)
  [ -n "$mirror" ] || mirror=$(awk '$1 == "deb" && $3 !~ /security/ {print $2; exit}' /etc/apt/sources.list 2>/dev/null || true)
  [ -n "$mirror" ] || { echo "podman-setup: no Debian mirror found in apt's sources" >&2; exit 1; }
  rootfs=$(mktemp -d)
  debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >/dev/null
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  tar -C "$rootfs" -c . | podman import --change 'CMD ["/bin/bash"]' - debian:bookworm-slim >/dev/null
  rm -rf "$rootfs"
fi

# The API service, unless one answers on the socket (a socket file left by a service
# that has gone answers nothing: it is replaced).
service_answers() { podman --url "unix://$socket" version >/dev/null 2>&1; }
if ! service_answers; then
  rm -f $socket
  nohup podman system service --time=0 "unix://$socket" >/run/podman/service.log 2>&1 &
  echo $! > /run/podman/service.pid
  for _ in 1 2 3 4 5 6 7 8 9 10; do service_answers && break; sleep 0.5; done
fi

# The healthcheck runner: every 2 s, each container with a healthcheck is checked.
pidfile=/run/podman/healthchecks.pid
if [ ! -f $pidfile ] || ! kill -0 "$(cat $pidfile)" 2>/dev/null; then
  nohup sh -c 'while sleep 2; do
    for state in starting healthy unhealthy; do podman ps -q --filter health=$state; done |
      while read -r id; do podman healthcheck run "$id" >/dev/null 2>&1 || true; done
  done' >/dev/null 2>&1 &
  echo $! > $pidfile
fi
echo "podman-setup: ready; export DOCKER_HOST=unix://$socket"
