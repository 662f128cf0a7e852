#!/usr/bin/env bash
# Submits a sharded generate as a SLURM job array and a merge job that runs after it.
# Usage: OUT=data/big SCENES=4000 SEED=1 bash scripts/slurm/submit.sh NUM_SHARDS
# Other settings (environment): OBJECTS, BIN, EXTRA (more generate flags, e.g. "--pile-style
# mixed --samples-per-scene 3"), PACK=1 (each shard becomes one .tar file; see generate.sbatch). Prints the two job ids. The jobs run, and write their
# slurm-*.out logs, in the folder submit.sh is run from (the repository root: BIN and OBJECTS
# default to paths relative to it).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=${1:?usage: submit.sh NUM_SHARDS}
: "${OUT:?set OUT, the dataset folder}"
array=$(sbatch --parsable --array=0-$((n - 1)) --export=ALL "$here/generate.sbatch")
merge=$(sbatch --parsable --dependency=afterok:"$array" --export=ALL,NUM_SHARDS="$n" \
  "$here/merge.sbatch")
echo "generate array $array, merge $merge"
