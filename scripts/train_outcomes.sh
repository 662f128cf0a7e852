#!/usr/bin/env bash
# Issue 38's default model: every candidate of every pile (scripts/make_corpus_all.sh), outcome
# heads beside C, pile-batched steps, depth noise drawn from zero up to twice the default, warm
# started from the previous default (its C weights; the heads start fresh). Resumable: run it
# again with the same arguments and the run continues from runs/outcomes/checkpoint.pt (the
# budget counts the epochs already run).
#
#   bash scripts/train_outcomes.sh [MINUTES (55)] [INIT (the previous default: models/default/
#                                   best.model at commit 2ffdc72, taken from git)]
# Environment: DATA (data/corpus-all), RUN (runs/outcomes), BIN (build/shelfpick).
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-55}
init=${2:-runs/previous-default.model}
if [ "$init" = runs/previous-default.model ] && [ ! -f "$init" ]; then
  mkdir -p runs
  git show 2ffdc72:models/default/best.model > "$init.tmp" && mv "$init.tmp" "$init"
fi
DATA=${DATA:-data/corpus-all}
RUN=${RUN:-runs/outcomes}
BIN=${BIN:-build/shelfpick}
data=()
for d in "$DATA"/*/; do data+=(--data "${d%/}"); done
resume=()
[ -f "$RUN/checkpoint.pt" ] && resume=(--resume)
"$BIN" train "${data[@]}" --run "$RUN" --init "$init" --preset lite --width 0.5 --outcomes 3 \
  --pile-batch --batch 32 --lr 5e-4 --lr-late 1e-4 --lr-drop-epoch 1000 --epochs 1000 \
  --max-minutes "$minutes" --lr-drop-fraction 0.6 --samples-per-epoch 12000 --val-fraction 0.03 \
  --noise gaussian=3,dropout=0.02,scale=0.006,edge=2 --noise-from-zero --seed 38 --threads 2 \
  --quiet "${resume[@]}"
