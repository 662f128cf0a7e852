#!/usr/bin/env bash
# One shard of a dataset per array task (generate --shard auto reads SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT). Submit both jobs with scripts/slurm/submit.sh, or by hand:
#   sbatch --array=0-7 --export=ALL,OUT=data/big,SEED=1,SCENES=4000 scripts/slurm/generate.sbatch
# A task that is killed or preempted continues where it stopped when it runs again (requeue).
# PACK=1: the finished shard is packed into one file, OUT-shard-K.tar (shelfpick pack), and its
# folder removed: one file per task instead of thousands on the cluster filesystem; every reader
# (merge, train, evaluate, export) opens the .tar in place.
#SBATCH --job-name=shelfpick-generate
#SBATCH --cpus-per-task=2
#SBATCH --requeue
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail
: "${OUT:?set OUT, the dataset folder (shards go to OUT-shard-K)}"
BIN=${BIN:-build/shelfpick}
OBJECTS=${OBJECTS:-configs/objects/various.json}
SEED=${SEED:-1}
SCENES=${SCENES:-100}
EXTRA=${EXTRA:-}
task=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
shard="$OUT-shard-$task"
if [ "${PACK:-0}" = 1 ] && [ -f "$shard.tar" ]; then exit 0; fi  # packed by an earlier run
# shellcheck disable=SC2086
"$BIN" generate --objects "$OBJECTS" --seed "$SEED" --scenes "$SCENES" --shard auto \
  --workers "${SLURM_CPUS_PER_TASK:-0}" --quiet $EXTRA --out "$shard"
if [ "${PACK:-0}" = 1 ]; then
  "$BIN" pack --data "$shard" --out "$shard.tar"
  rm -rf "$shard"
fi
