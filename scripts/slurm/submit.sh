#!/usr/bin/env bash
# Submits a sharded generate as a SLURM job array and a merge job that runs after it.
# Usage: OUT=data/big SCENES=4000 SEED=1 bash scripts/slurm/submit.sh NUM_SHARDS
# Other settings (environment): OBJECTS, BIN, EXTRA (more generate flags, e.g. "--pile-style
# mixed --samples-per-scene 3"). Prints the two job ids.
set -euo pipefail
cd "$(dirname "$0")/../.."
n=${1:?usage: submit.sh NUM_SHARDS}
: "${OUT:?set OUT, the dataset folder}"
array=$(sbatch --parsable --array=0-$((n - 1)) --export=ALL scripts/slurm/generate.sbatch)
merge=$(sbatch --parsable --dependency=afterok:"$array" --export=ALL,NUM_SHARDS="$n" \
  scripts/slurm/merge.sbatch)
echo "generate array $array, merge $merge"
