#!/usr/bin/env bash
# Issue 38's training corpus: every (E, S) candidate of every pile simulated (the oracle's view),
# `same`, `various` and random box sets (as segdata draws them: 2-5 types, sides 60-160 x 60-170
# x 15-60 mm; `novel` stays out, it is the trials' unseen set) x every pile style, 3-10 boxes
# per pile (flat and spread: 3-9, ten of the tallest do not fit). One dataset folder per
# (set, style), seeds 38001..38018. Resumable: run it again and every dataset continues where it
# stopped; shardable as make_corpus.sh (SHARD/NUM_SHARDS, then shelfpick merge per dataset).
#
#   bash scripts/make_corpus_all.sh                    # data/corpus-all/{same,various,random}-{style}
#   PILES=2400 bash scripts/make_corpus_all.sh         # issue 38's 10x: 43,200 piles (about 6.5 h
#                                                      # on 2 cores; shard it on a cluster)
# Environment: OUT (data/corpus-all), PILES per dataset (200 -> 3,600 piles), WORKERS (all
# cores), SHARD/NUM_SHARDS (0/1), BIN (build/shelfpick).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-data/corpus-all}
PILES=${PILES:-200}
WORKERS=${WORKERS:-0}
SHARD=${SHARD:-0}
NUM_SHARDS=${NUM_SHARDS:-1}
BIN=${BIN:-build/shelfpick}
suffix=""
[ "$NUM_SHARDS" -gt 1 ] && suffix="-$SHARD"
seed=38000
start=$(date +%s)
for set in same various random; do
  for style in flat spread upright leaning books mixed; do
    seed=$((seed + 1))
    dir="$OUT/$set-$style$suffix"
    most=10
    { [ "$style" = flat ] || [ "$style" = spread ]; } && most=9
    objects=$set random=()
    if [ "$set" = random ]; then objects=same random=(--random-sets 1); fi
    echo "== $dir (seed $seed)"
    "$BIN" generate --objects "configs/objects/$objects.json" --config "configs/corpus/$style.json" \
      --min-objects 3 --num-objects "$most" "${random[@]}" --scenes "$PILES" --seed "$seed" \
      --samples-per-scene 0 --workers "$WORKERS" --shard "$SHARD" --num-shards "$NUM_SHARDS" \
      --out "$dir" --quiet
  done
done
echo "corpus: $OUT, $(( $(date +%s) - start )) s"
