#!/usr/bin/env bash
# End to end on a real Slurm: install Debian's slurm-wlm and munge, start a one-node
# cluster (slurmctld + slurmd from a generated slurm.conf), submit a tiny experiment with
# the submit.sh that `experiment --emit-jobs slurm` writes, requeue one training while it
# runs (`scontrol requeue`) and cancel another (`scancel`), then check that the report
# job built the report and closed the manifest, and that submitting again finishes the
# cancelled training. Needs root on Debian (apt-get); elsewhere it says it skipped.
#
#   tests/slurm/e2e.sh            # uses target/release/brickgrasp (BRICKGRASP=... to override)
#
# Everything it starts is stopped on exit; its files live in one temporary folder
# (E2E_KEEP=1 keeps it, to read the logs).
set -euo pipefail
cd "$(dirname "$0")/../.."

skip() { echo "slurm e2e: skipped: $*"; exit 0; }
[ "$(id -u)" -eq 0 ] || skip "needs root (it installs slurm-wlm and munge and starts their daemons)"
command -v apt-get >/dev/null 2>&1 || skip "needs apt-get (Debian)"
[ -f /etc/debian_version ] || skip "needs Debian"

BRICKGRASP="${BRICKGRASP:-$PWD/target/release/brickgrasp}"
[ -x "$BRICKGRASP" ] || { echo "slurm e2e: no binary at $BRICKGRASP (cargo build --release)" >&2; exit 1; }
BRICKGRASP="$(cd "$(dirname "$BRICKGRASP")" && pwd)/$(basename "$BRICKGRASP")"

started=$(date +%s)
if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
fi

W="$(mktemp -d /tmp/brickgrasp-slurm-e2e.XXXXXX)"
chmod 755 "$W"
PIDS=()
cleanup() {
  local code=$?
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  local daemons=()
  for f in "$W"/slurmctld.pid "$W"/slurmd.pid "$W"/munged.pid; do
    [ -f "$f" ] && daemons+=("$(cat "$f")")
  done
  for pid in "${daemons[@]}"; do kill "$pid" 2>/dev/null || true; done
  # slurmctld saves its state as it stops: removing the folder before it has exited
  # raced with that write ("cannot remove .../state: Directory not empty") and failed CI
  # after the test itself had passed. Wait for the daemons (up to 15 s) first.
  for _ in $(seq 150); do
    local alive=0
    for pid in "${daemons[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  if [ "$code" -ne 0 ]; then
    echo "slurm e2e: FAILED ($code); logs:" >&2
    for log in "$W"/*.log "$W"/exp/logs/*.log; do
      [ -f "$log" ] && { echo "== $log" >&2; tail -n 30 "$log" >&2; }
    done
  fi
  if [ "${E2E_KEEP:-0}" = 1 ]; then
    echo "kept $W" >&2
  elif ! rm -rf "$W" 2>/dev/null; then
    # A scratch folder left in /tmp is not the test's result.
    sleep 1
    rm -rf "$W" 2>/dev/null || echo "slurm e2e: could not remove $W" >&2
  fi
  exit "$code"
}
trap cleanup EXIT

fail() { echo "slurm e2e: FAILED: $*" >&2; exit 1; }

# --- munge: its own key and socket, so that a munged already running is left alone.
mkdir -p "$W/munge"
chmod 700 "$W/munge"
dd if=/dev/urandom of="$W/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$W/munge/munge.key"
MUNGE_SOCKET="$W/munge/munge.socket"
munged --force --key-file="$W/munge/munge.key" --socket="$MUNGE_SOCKET" \
  --pid-file="$W/munged.pid" --log-file="$W/munged.log" --seed-file="$W/munge/munge.seed"
for _ in $(seq 50); do [ -S "$MUNGE_SOCKET" ] && break; sleep 0.1; done
[ -S "$MUNGE_SOCKET" ] || fail "munged did not start"

# --- slurm.conf for this one node.
HOST="$(hostname -s)"
CPUS="$(nproc)"
MEM_MB=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))
mkdir -p "$W/state" "$W/spool"
export SLURM_CONF="$W/slurm.conf"
cat > "$SLURM_CONF" <<CONF
ClusterName=brickgrasp-e2e
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
CredType=cred/munge
SlurmctldPort=16817
SlurmdPort=16818
StateSaveLocation=$W/state
SlurmdSpoolDir=$W/spool
SlurmctldPidFile=$W/slurmctld.pid
SlurmdPidFile=$W/slurmd.pid
SlurmctldLogFile=$W/slurmctld.log
SlurmdLogFile=$W/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
SchedulerParameters=defer_batch
MinJobAge=600
KillWait=30
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=e2e Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF

slurmctld -f "$SLURM_CONF" -i
slurmd -f "$SLURM_CONF"
for _ in $(seq 60); do
  state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)
  case "$state" in idle*|mixed*|allocated*) break ;; esac
  sleep 1
done
case "${state:-}" in idle*|mixed*|allocated*) ;; *) fail "the node is not up (sinfo: ${state:-none})" ;; esac
echo "slurm e2e: cluster up ($HOST, $CPUS CPUs) in $(( $(date +%s) - started )) s"

# --- the experiment: two algorithms x one seed, tiny trainings that checkpoint often.
EXP="$W/exp"
"$BRICKGRASP" experiment --algos sac,sac-mean --seeds 1 --config tests/slurm/tiny.toml \
  --threads 1 --out "$EXP" --emit-jobs slurm --time 10 --max-running 2 >/dev/null
grep -q -- '--requeue' "$EXP/jobs.slurm" || fail "jobs.slurm asks for no --requeue"
export BRICKGRASP
out=$(bash "$EXP/submit.sh")
echo "$out"
ARRAY=$(echo "$out" | sed -n 's/^trainings: array job \([0-9]*\);.*/\1/p')
REPORT=$(echo "$out" | sed -n 's/.*report: job \([0-9]*\).*/\1/p')
[ -n "$ARRAY" ] && [ -n "$REPORT" ] || fail "submit.sh printed no job ids"

# The manifest as one line: the experiment's status, each run's, and whether it is closed.
manifest() {
  python3 -c 'import json, sys
m = json.load(open(sys.argv[1]))
runs = " ".join(r["dir"] + "=" + r["status"] for r in m["runs"])
print(m.get("status"), runs, "closed" if m.get("finished_at") else "open")' "$EXP/manifest.json"
}
state_of() { squeue -h -j "$1" -o %T 2>/dev/null | head -n 1; }
wait_running() {  # $1 job, until it runs and its run folder has a checkpoint ($2)
  for _ in $(seq 240); do
    [ "$(state_of "$1")" = RUNNING ] && [ -f "$2/checkpoint/meta.json" ] && return 0
    sleep 0.5
  done
  fail "$1 never ran to its first checkpoint (state: $(state_of "$1"))"
}
run0="$EXP/sac-s0"
run1="$EXP/sac-mean-s0"
wait_running "${ARRAY}_0" "$run0"
scontrol requeue "${ARRAY}_0"
echo "slurm e2e: requeued ${ARRAY}_0 while it ran"
# Slurm holds a requeued job back (its begin time moves on by minutes); once it is
# pending again, let it start now, to keep the run short.
for _ in $(seq 120); do [ "$(state_of "${ARRAY}_0")" = PENDING ] && break; sleep 0.5; done
scontrol show job "${ARRAY}_0" | grep -o 'JobState=[^ ]*\|Reason=[^ ]*\|EligibleTime=[^ ]*\|StartTime=[^ ]*' | tr '\n' ' '; echo
scontrol update JobId="${ARRAY}_0" StartTime=now || true
wait_running "${ARRAY}_1" "$run1"
scancel "${ARRAY}_1"
echo "slurm e2e: cancelled ${ARRAY}_1 while it ran"

# The report job starts once the whole array has ended (afterany).
for _ in $(seq 600); do
  [ -z "$(state_of "$REPORT")" ] && break
  sleep 1
done
[ -z "$(state_of "$REPORT")" ] || fail "the report job did not finish"
[ -f "$run0/done.json" ] || fail "the requeued training did not finish after its requeue"
grep -q "attempt 2" "$EXP"/logs/slurm-"${ARRAY}"_0.log || fail "the requeued task's log shows no second attempt"
[ ! -f "$run1/done.json" ] || fail "the cancelled training finished anyway"
[ -f "$EXP/report/results.md" ] || fail "the report job built no report/results.md"
echo "slurm e2e: manifest after the first round: $(manifest)"
case "$(manifest)" in
  *"sac-s0=done sac-mean-s0=interrupted closed") ;;
  *) fail "manifest.json: $(manifest)" ;;
esac

# Submitting again resumes the cancelled training from its checkpoint; the finished one
# is left as it is.
out=$(bash "$EXP/submit.sh")
REPORT=$(echo "$out" | sed -n 's/.*report: job \([0-9]*\).*/\1/p')
for _ in $(seq 600); do [ -z "$(state_of "$REPORT")" ] && break; sleep 1; done
[ -f "$run1/done.json" ] || fail "the cancelled training did not finish when submitted again"
[ ! -e "$EXP/stale" ] || fail "a training was started over instead of resumed: $(ls "$EXP/stale")"
grep -q "is done" "$EXP"/logs/slurm-*_0.log || fail "the finished training was not left as it was"
[ "$(manifest)" = "done sac-s0=done sac-mean-s0=done closed" ] || fail "manifest.json: $(manifest)"
echo "slurm e2e: passed in $(( $(date +%s) - started )) s"
