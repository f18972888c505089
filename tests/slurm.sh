#!/bin/bash
# deploy/slurm/workers.sbatch under a real Slurm: a one-node cluster on this machine (munge,
# slurmctld, slurmd from Debian's packages, configured in a temporary directory), a real
# coordinator, `sbatch --array=1-2` with the environment the docs give. Checks that both
# array tasks register, a sweep finishes with every result once, `scancel` of a task
# while it trains hands its job back (the other finishes it), and the tasks' logs land
# where the script says. Exit 2: this machine cannot run the daemons (skipped, said why).
#   bash tests/slurm.sh [build]
set -u
B=${1:-build}
B=$(cd "$B" && pwd)
SRC=$(cd "$(dirname "$0")/.." && pwd)
. "$SRC/tests/script_lib.sh"
skip() { echo "slurm: skipped: $*"; exit 2; }
for p in munged mungekey slurmctld slurmd sbatch squeue scancel; do
  command -v "$p" > /dev/null || skip "$p is not installed (deploy/install-deps.sh installs it)"
done
[ "$(id -u)" = 0 ] || skip "the daemons are started as root here"
D=$(mktemp -d); chmod 755 "$D"; CP=""; MUNGE=""; CTLD=""; SLURMD=""
# At the end: every task cancelled and gone before the daemons stop (a step outlives
# slurmd otherwise), then the daemons, then the directory.
cleanup() {
  if [ -n "$CTLD" ]; then
    scancel --quiet --full --user=root 2>/dev/null
    for _ in $(seq 50); do [ -z "$(squeue -h 2>/dev/null)" ] && break; sleep 0.2; done
  fi
  stop $CP $SLURMD $CTLD $MUNGE
  sleep 0.5
  rm -rf "$D"
}
trap cleanup EXIT
# A port nothing listens on (ss lists the listening ones).
free_port() {
  local p
  while p=$(shuf -i 20000-60000 -n 1); ss -ltnH "sport = :$p" 2>/dev/null | grep -q .; do :; done
  echo "$p"
}
host=$(hostname -s)

# munge, on a socket of its own.
mkdir -p "$D/munge" && chmod 700 "$D/munge"
mungekey --create --keyfile="$D/munge/munge.key" > /dev/null 2>&1 || skip "mungekey failed"
munged --force --foreground --socket="$D/munge/sock" --key-file="$D/munge/munge.key" \
  --pid-file="$D/munge/pid" --log-file="$D/munge/log" --seed-file="$D/munge/seed" > /dev/null 2>&1 &
MUNGE=$!
for _ in $(seq 50); do [ -S "$D/munge/sock" ] && break; sleep 0.1; done
[ -S "$D/munge/sock" ] || skip "munged did not start: $(tail -2 "$D/munge/log" 2>/dev/null)"

# A one-node cluster: this machine's CPUs and memory, no cgroups (linuxproc tracking).
cpus=$(nproc); mem=$(( $(awk '/MemTotal/ { print $2 }' /proc/meminfo) / 1024 - 512 ))
mkdir -p "$D/state" "$D/spool" "$D/run"
cat > "$D/slurm.conf" <<C
ClusterName=tells-test
SlurmctldHost=$host
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$D/munge/sock
CredType=cred/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/run/slurmctld.pid
SlurmdPidFile=$D/run/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
MpiDefault=none
ReturnToService=2
KillWait=30
SchedulerType=sched/backfill
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
C
export SLURM_CONF="$D/slurm.conf"
slurmctld -D -i > "$D/slurmctld.out" 2>&1 &
CTLD=$!
slurmd -D > "$D/slurmd.out" 2>&1 &
SLURMD=$!
for _ in $(seq 100); do sinfo -h -o %T 2>/dev/null | grep -qx idle && break; sleep 0.2; done
sinfo -h -o %T 2>/dev/null | grep -qx idle ||
  skip "the node did not come up: $(tail -3 "$D/slurmctld.log" "$D/slurmd.log" 2>/dev/null | tr '\n' ' ')"

# The coordinator, with tokens, and the environment the docs give the array.
printf 'admin-token admin tester\nworker-token worker\n' > "$D/auth.txt"
"$B/server/tells-coordinator" --listen 127.0.0.1:0 --port-file "$D/port" --db "$D/c.db" --auth-file "$D/auth.txt" \
  --heartbeat-ms 300 --lease-ms 3000 > "$D/coordinator.log" 2>&1 &
CP=$!
for _ in $(seq 100); do [ -s "$D/port" ] && break; sleep 0.05; done
export TELLS_COORDINATOR=127.0.0.1:$(cat "$D/port") TELLS_TOKEN=worker-token
export PATH="$B/worker:$PATH" TMPDIR="$D"
tells() { TELLS_TOKEN=admin-token "$B/client/tells" "$@"; }
cat > "$D/s.yaml" <<Y
name: slurm
game: nav5x5
alice:
  beta: [0.025, -0.025]
  steps: 20000
bob:
  per_alice: 2
  steps: 2000000
  eval_episodes: 500
Y
tells submit "$D/s.yaml" > /dev/null || { echo "slurm: submit failed"; exit 1; }
array=$(cd "$D" && sbatch --parsable --array=1-2 --cpus-per-task=1 --mem=300M "$SRC/deploy/slurm/workers.sbatch") ||
  { echo "slurm: sbatch failed"; exit 1; }
echo "slurm: array job $array"
for _ in $(seq 150); do [ "$(tells workers 2>/dev/null | grep -c "slurm-${array}-")" = 2 ] && break; sleep 0.2; done
check "both array tasks registered" "$(tells workers | grep -c "slurm-${array}-")" 2

# Cancel task 1 while it holds a Bob (running or queued; each takes seconds): it hands
# the job back, task 2 finishes it.
for _ in $(seq 300); do
  victim=$(sqlite3 "$D/c.db" "SELECT id FROM jobs WHERE role = 'bob' AND state = 3 AND worker IN (SELECT id FROM workers WHERE name = 'slurm-${array}-1') LIMIT 1")
  [ -n "$victim" ] && break; sleep 0.1
done
check "task 1 trains a Bob" "$([ -n "$victim" ] && echo yes)" yes
scancel "${array}_1"
for _ in $(seq 100); do grep -q "job $victim handed back" "$D/tells-worker-${array}_1.log" 2>/dev/null && break; sleep 0.1; done
check "task 1 handed its Bob back on SIGTERM" "$(grep -c "job $victim handed back" "$D/tells-worker-${array}_1.log")" 1
status=$(wait_done tells slurm 300)
echo "slurm: $status"
check "sweep done" "$(echo "$status" | grep -c ': done ')" 1
check "results recorded once" "$(sqlite3 "$D/c.db" 'SELECT count(*) FROM results')" 6
check "jobs done" "$(sqlite3 "$D/c.db" 'SELECT count(*) FROM jobs WHERE state = 4')" 6
check "the cancelled task's Bob was finished by the other" \
  "$(sqlite3 "$D/c.db" "SELECT w.name FROM jobs j JOIN workers w ON w.id = j.worker WHERE j.id = ${victim:-0}")" "slurm-${array}-2"
check "task logs where the script says" "$(ls "$D" | grep -c "^tells-worker-${array}_[12].log$")" 2
for _ in $(seq 50); do [ -z "$(squeue -h -j "$array" 2>/dev/null)" ] && break; sleep 0.2; done
scancel "$array" 2>/dev/null  # task 2 is a worker: it runs until told to stop
exit $fail
