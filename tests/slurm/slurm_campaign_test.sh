#!/bin/bash
# A campaign as a Slurm job array on a single-node cluster started here.
#
# Installs Debian's slurm-wlm and munge with apt-get if missing, starts munged
# (its own key and socket in a temporary folder), slurmctld and slurmd on
# loopback with a slurm.conf written to that folder, submits
#   sbatch --array=0-3  griplab campaign C --shard $SLURM_ARRAY_TASK_ID/4
# waits for it, merges the four shards and checks that the merged runs.csv
# equals an unsharded run's (the wall-clock columns runtime.wall_s and
# runtime.real_time_factor aside). Every daemon is stopped by its pid on exit,
# also on failure. Exit 77 (ctest SKIP_RETURN_CODE) when Slurm cannot be
# installed or started here.
#
# usage: slurm_campaign_test.sh GRIPLAB_BINARY SOURCE_DIR
set -u
GRIPLAB=$(readlink -f "$1")
SRC=$(readlink -f "$2")
SKIP=77
STEP_TIMEOUT=${SLURM_TEST_TIMEOUT:-240}

log() { echo "slurm_campaign: $*" >&2; }
skip() { log "SKIP: $*"; exit $SKIP; }

# ---------------------------------------------------------------- install
need_install=0
for b in munged slurmctld slurmd sbatch squeue sinfo scancel; do
  command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] || need_install=1
done
if [ $need_install = 1 ]; then
  if [ "$(id -u)" != 0 ]; then skip "slurm-wlm/munge missing and not root (apt-get needs root)"; fi
  log "installing slurm-wlm and munge with apt-get"
  export DEBIAN_FRONTEND=noninteractive
  timeout 600 apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1 ||
    { timeout 300 apt-get update >/dev/null 2>&1 &&
      timeout 600 apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1; } ||
    skip "apt-get install slurm-wlm munge failed"
fi
export PATH="$PATH:/usr/sbin:/sbin"
# slurmd runs the job steps as the submitting user; as root that is root.
[ "$(id -u)" = 0 ] || skip "a single-node cluster needs root here (slurmd)"

# ---------------------------------------------------------------- cluster
T=$(mktemp -d /tmp/griplab_slurm_XXXXXX)
chmod 755 "$T"
PIDS=()
cleanup() {
  local rc=$?
  if [ -n "${JOB:-}" ]; then scancel "$JOB" >/dev/null 2>&1; fi
  # Give slurmd a moment to reap cancelled steps, then stop the daemons by pid, newest first.
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do kill "${PIDS[i]}" 2>/dev/null; done
  for p in "${PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null
    wait "$p" 2>/dev/null
  done
  if [ $rc != 0 ] && [ $rc != $SKIP ]; then
    log "failed (rc $rc); logs:"
    for f in "$T"/*.log "$T"/job_*.out; do [ -f "$f" ] && { echo "== $f"; tail -n 30 "$f"; } >&2; done
  fi
  rm -rf "$T"
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
CTLD_PORT=$(free_port)
SLURMD_PORT=$(free_port)
HOST=$(hostname -s)
NODE=griplabnode
CPUS=$(nproc)

# munge: own key, socket and state in $T.
mkdir -p "$T/munge" && chmod 711 "$T/munge"
if command -v mungekey >/dev/null 2>&1 || [ -x /usr/sbin/mungekey ]; then
  mungekey --create --keyfile="$T/munge/munge.key" >/dev/null 2>&1 || dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 2>/dev/null
else
  dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 2>/dev/null
fi
chmod 600 "$T/munge/munge.key"
MUNGE_SOCK="$T/munge/munge.socket"
munged -F --force --key-file="$T/munge/munge.key" --socket="$MUNGE_SOCK" --pid-file="$T/munge/munged.pid" \
  --seed-file="$T/munge/munged.seed" >"$T/munged.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 50); do [ -S "$MUNGE_SOCK" ] && break; sleep 0.1; done
[ -S "$MUNGE_SOCK" ] || skip "munged did not start ($(tail -n 3 "$T/munged.log" 2>/dev/null | tr '\n' ' '))"

mkdir -p "$T/state" "$T/spool"
export SLURM_CONF="$T/slurm.conf"
cat >"$SLURM_CONF" <<CONF
ClusterName=griplabtest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCK
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
MaxArraySize=100
NodeName=$NODE NodeAddr=127.0.0.1 NodeHostname=$HOST CPUs=$CPUS State=UNKNOWN
PartitionName=test Nodes=$NODE Default=YES MaxTime=30 State=UP
CONF

slurmctld -D -c -f "$SLURM_CONF" >"$T/slurmctld.out.log" 2>&1 &
PIDS+=($!)
slurmd -D -N "$NODE" -f "$SLURM_CONF" >"$T/slurmd.out.log" 2>&1 &
PIDS+=($!)
ok=0
for _ in $(seq 300); do
  state=$(timeout 5 sinfo -h -N -n "$NODE" -o %T 2>/dev/null | head -n 1)
  case "$state" in idle*) ok=1; break ;; esac
  sleep 0.2
done
[ $ok = 1 ] || skip "the single-node cluster did not come up (node state '${state:-none}'; see $T/slurmctld.log)"
log "cluster up: node $NODE idle, slurmctld on 127.0.0.1:$CTLD_PORT"

# ---------------------------------------------------------------- campaign
cat >"$T/campaign.json" <<JSON
{
  "name": "slurm_test",
  "scenario": "$SRC/experiments/campaigns/brake_straight.json",
  "samples": 6,
  "seed": 3,
  "vary": { "road.mu": { "uniform": [0.3, 1.0] }, "initial.speed_kph": { "normal": [60, 5] },
            "vehicle.mass_kg": { "uniform": [1050, 1400] } },
  "controllers": [ { "abs": "baseline" }, { "abs": "peak_aware" } ],
  "set": { "duration_s": 2, "maneuver.start_s": 0.2 }
}
JSON
cat >"$T/shard.sbatch" <<JOB
#!/bin/sh
#SBATCH --job-name=griplab_campaign
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=5
#SBATCH --output=$T/job_%A_%a.out
exec "$GRIPLAB" campaign "$T/campaign.json" --out "$T/shard_\$SLURM_ARRAY_TASK_ID" --shard "\$SLURM_ARRAY_TASK_ID/4" --jobs 1
JOB
JOB=$(timeout 30 sbatch --parsable --array=0-3 --chdir="$T" "$T/shard.sbatch") || { log "sbatch failed"; exit 1; }
JOB=${JOB%%;*}
log "submitted job array $JOB"
# Meanwhile the unsharded reference run.
"$GRIPLAB" campaign "$T/campaign.json" --out "$T/all" --jobs 1 >/dev/null || { log "unsharded campaign failed"; exit 1; }
deadline=$((SECONDS + STEP_TIMEOUT))
while [ -n "$(squeue -h -j "$JOB" -o %i 2>/dev/null)" ]; do
  [ $SECONDS -lt $deadline ] || { log "job array $JOB did not finish in ${STEP_TIMEOUT} s"; squeue >&2; exit 1; }
  sleep 0.5
done
for k in 0 1 2 3; do
  [ -f "$T/shard_$k/summary.json" ] || { log "shard $k wrote no summary.json"; exit 1; }
done
"$GRIPLAB" merge "$T"/shard_0 "$T"/shard_1 "$T"/shard_2 "$T"/shard_3 --out "$T/merged" || { log "merge failed"; exit 1; }

# ---------------------------------------------------------------- check
python3 - "$T/all/runs.csv" "$T/merged/runs.csv" <<'PY' || exit 1
import csv, sys
def rows(p):
    with open(p, newline="") as f:
        r = list(csv.reader(f))
    keep = [i for i, h in enumerate(r[0]) if h not in ("runtime.wall_s", "runtime.real_time_factor")]
    return [[row[i] for i in keep] for row in r]
a, m = rows(sys.argv[1]), rows(sys.argv[2])
assert len(a) == 1 + 6 * 2, f"unsharded run has {len(a) - 1} rows, expected 12"
assert a == m, "merged rows differ from the unsharded run"
assert all(not row[-1] for row in a[1:]), "a run failed"
keys = {(row[0], row[1]) for row in m[1:]}
assert len(keys) == 12, "duplicate rows"
print("slurm_campaign: merged job-array result equals the unsharded run (12 rows)")
PY
