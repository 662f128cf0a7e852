#!/usr/bin/env bash
# Joins the shards of generate.sbatch into OUT once every array task has succeeded
# (submit.sh makes it depend on the array with --dependency=afterok).
#SBATCH --job-name=shelfpick-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
: "${OUT:?set OUT, the dataset folder}"
: "${NUM_SHARDS:?set NUM_SHARDS, the array size}"
BIN=${BIN:-build/shelfpick}
shards=()
for ((k = 0; k < NUM_SHARDS; k++)); do
  # A packed shard (PACK=1 in generate.sbatch) is read in place.
  if [ -f "$OUT-shard-$k.tar" ]; then shards+=("$OUT-shard-$k.tar"); else shards+=("$OUT-shard-$k"); fi
done
exec "$BIN" merge --out "$OUT" "${shards[@]}"
