#!/usr/bin/env bash
# The training corpus of the shipped model (docs/training.md): the `same` and `various` object
# sets (never `novel`, which is kept for testing) x every pile style of configs/corpus/, 4-10
# boxes per pile, K sampled candidates per pile. One dataset folder per (set, style), so that
# `train` can weight them. Resumable: run it again and every dataset continues where it stopped.
#
#   bash scripts/make_corpus.sh                 # data/corpus/{same,various}-{style}
#   PILES=50 OUT=/tmp/c bash scripts/make_corpus.sh   # a small one
#   SHARD=3 NUM_SHARDS=8 bash scripts/make_corpus.sh  # one shard of each dataset (a cluster job);
#                                                     # then shelfpick merge per dataset
# Environment: OUT (data/corpus), PILES per dataset (350 -> 4,200 piles), K (3), WORKERS (all
# cores), SHARD/NUM_SHARDS (0/1), BIN (build/shelfpick).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-data/corpus}
PILES=${PILES:-350}
K=${K:-3}
WORKERS=${WORKERS:-0}
SHARD=${SHARD:-0}
NUM_SHARDS=${NUM_SHARDS:-1}
BIN=${BIN:-build/shelfpick}
suffix=""
[ "$NUM_SHARDS" -gt 1 ] && suffix="-$SHARD"
seed=17000
start=$(date +%s)
for set in same various; do
  for style in flat spread upright leaning books mixed; do
    seed=$((seed + 1))
    dir="$OUT/$set-$style$suffix"
    # flat and spread drop boxes at even intervals: 10 various boxes (40 mm + 10 mm gap each)
    # would need 510 mm, the shelf is 500 mm high; 9 fit.
    count=()
    if [ "$set" = various ] && { [ "$style" = flat ] || [ "$style" = spread ]; }; then
      count=(--num-objects 9)
    fi
    echo "== $dir (seed $seed)"
    "$BIN" generate --objects "configs/objects/$set.json" --config "configs/corpus/$style.json" \
      "${count[@]}" --scenes "$PILES" --seed "$seed" --samples-per-scene "$K" \
      --workers "$WORKERS" --shard "$SHARD" --num-shards "$NUM_SHARDS" --out "$dir" --quiet
  done
done
echo "corpus: $OUT, $(( $(date +%s) - start )) s"
