#!/usr/bin/env bash
# End-to-end test of generate --shard auto on a real SLURM (issue 21): starts munged, slurmctld
# and slurmd on this machine (a one-node cluster in a temporary folder, its own ports), submits
# scripts/slurm/submit.sh with a 4-task array and the merge job after it, waits, and checks
# that the merged dataset equals a single-process run with the same seed (diff -r); then again
# with PACK=1 (each shard packed into one .tar that merge reads in place).
# Usage: tests/slurm_local.sh BIN   (the shelfpick binary). Exit 0: identical.
set -euo pipefail
bin=$(readlink -f "${1:?usage: slurm_local.sh BIN}")
root=$(cd "$(dirname "$0")/.." && pwd)
for tool in munged slurmctld slurmd sbatch squeue sinfo; do
  command -v "$tool" > /dev/null || { echo "slurm_local: $tool missing (apt-get install slurm-wlm munge)"; exit 1; }
done
t=$(mktemp -d /tmp/shelfpick-slurm.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -9 "$p" 2> /dev/null || true; done
  [ "${KEEP:-0}" = 1 ] || rm -rf "$t"
}
trap cleanup EXIT
mkdir -p "$t"/{munge,state,spool,log}
chmod 711 "$t/munge"
# munge: a key of our own and a socket of our own (--force: the test may run as root).
dd if=/dev/urandom of="$t/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$t/munge/munge.key"
munged --force --foreground --socket="$t/munge/socket" --key-file="$t/munge/munge.key" \
  --pid-file="$t/munge/pid" --log-file="$t/munge/log" --seed-file="$t/munge/seed" \
  > "$t/log/munged.out" 2>&1 &
pids+=($!)
host=$(hostname -s)
cpus=$(nproc)
port=$((20000 + RANDOM % 20000))
user=$(id -un)
cat > "$t/slurm.conf" << CONF
ClusterName=shelfpick-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$t/munge/socket
StateSaveLocation=$t/state
SlurmdSpoolDir=$t/spool
SlurmctldPidFile=$t/slurmctld.pid
SlurmdPidFile=$t/slurmd.pid
SlurmctldLogFile=$t/log/slurmctld.log
SlurmdLogFile=$t/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
SchedulerType=sched/builtin
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$t/slurm.conf
slurmctld -D -i -f "$SLURM_CONF" > "$t/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" > "$t/log/slurmd.out" 2>&1 &
pids+=($!)
fail() {
  echo "slurm_local: $1"
  tail -n 20 "$t"/log/*.log "$t"/log/*.out "$t"/*.out 2> /dev/null || true
  exit 1
}
for _ in $(seq 1 60); do
  state=$(sinfo -h -o %T 2> /dev/null || true)
  [ "$state" = idle ] && break
  sleep 1
done
if [ "$state" != idle ]; then
  # The machine cannot run a SLURM node (an environment limit, not a shelfpick fault): say so
  # and skip (ctest SKIP_RETURN_CODE 77); every fault after this point fails the test.
  echo "slurm_local: SKIPPED: the local node never became idle (state '$state'):"
  tail -n 5 "$t"/log/*.log 2> /dev/null || true
  exit 77
fi

# The dataset: 8 small piles (64 x 64 images) in 4 shards, and the same in one process.
printf '{"camera": {"width": 64, "height": 64}}\n' > "$t/c.json"
common=(--objects "$root/configs/objects/various.json" --seed 11 --scenes 8 --num-objects 3)
"$bin" generate "${common[@]}" --config "$t/c.json" --workers 2 --quiet --out "$t/single" > /dev/null
cd "$t"  # the jobs write their logs here
# Loose shards, then packed ones (PACK=1: each task leaves OUT-shard-K.tar, merge reads them).
for pack in 0 1; do
  out="$t/data$pack"
  jobs=$(OUT="$out" SCENES=8 SEED=11 BIN="$bin" OBJECTS="$root/configs/objects/various.json" \
    PACK=$pack EXTRA="--num-objects 3 --config $t/c.json" bash "$root/scripts/slurm/submit.sh" 4)
  echo "slurm_local: PACK=$pack: $jobs"
  for _ in $(seq 1 300); do
    [ -z "$(squeue -h 2> /dev/null)" ] && break
    sleep 1
  done
  [ -z "$(squeue -h)" ] || fail "jobs still queued after 300 s"
  [ -f "$out/manifest.jsonl" ] || fail "the merge job wrote no dataset (PACK=$pack)"
  if [ "$pack" = 1 ]; then
    for k in 0 1 2 3; do
      [ -f "$out-shard-$k.tar" ] && [ ! -e "$out-shard-$k" ] || fail "shard $k was not packed"
    done
  fi
  diff -r --exclude=.lock "$t/single" "$out" > "$t/diff.txt" ||
    fail "merged dataset differs (PACK=$pack): $(head -5 "$t/diff.txt")"
  echo "slurm_local: PACK=$pack: 4-task array + merge = the single-process dataset ($(wc -l < "$out/manifest.jsonl") samples)"
done
