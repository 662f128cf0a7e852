#!/usr/bin/env bash
# The shipped default model's whole recipe (docs/training.md), resumable at every step:
#   1. the corpus (scripts/make_corpus.sh: 12 datasets, 4,200 piles);
#   2. two sizes trained side by side on the same wall-clock budget, one thread each:
#      lite (width 1/4, 128 x 128) and half (width 1/2, 128 x 128);
#   3. test sets, one per pile style and object set (seeds 19001.., never used for training);
#   4. the cross-table (evaluate) of both models on every test set -> runs/<size>/eval-*.json.
#   5. (CONTINUE > 0) the shipped model: runs/half's best.model trained on for CONTINUE more
#      minutes on both cores (--init, a new run folder runs/default, another seed so that the
#      epochs draw other samples first). models/default/best.model is its last.model, chosen
#      by closed-loop trials on tuning seeds (models/default/README.md).
# Usage: bash scripts/train_default.sh [BUDGET minutes per model (35)] [CONTINUE minutes (0)]
# Interrupted? Run it again: the corpus and test sets continue, training resumes (--resume).
set -euo pipefail
cd "$(dirname "$0")/.."
budget=${1:-35}
continue_min=${2:-0}
bin=build/shelfpick
bash scripts/make_corpus.sh
data=()
for d in data/corpus/*/; do data+=(--data "${d%/}"); done
common=(--batch 8 --lr 1e-3 --lr-late 1e-4 --lr-drop-epoch 1000 --epochs 1000
        --max-minutes "$budget" --lr-drop-fraction 0.75 --samples-per-epoch 3000
        --val-fraction 0.05 --noise default --seed 1 --threads 1 --quiet)
train_one() {  # name, model flags...
  local run=runs/$1
  shift
  local resume=()
  [ -f "$run/checkpoint.pt" ] && resume=(--resume)
  "$bin" train "${data[@]}" --run "$run" "$@" "${common[@]}" "${resume[@]}" > "$run.log" 2>&1
}
mkdir -p runs
train_one lite --preset lite &
train_one half --preset lite --width 0.5 &
wait
seed=19000
for set in same various novel; do
  for style in flat spread upright leaning books mixed; do
    seed=$((seed + 1))
    count=()
    case "$set/$style" in  # flat and spread stack at even intervals: what fits in 500 mm
      various/flat | various/spread) count=(--num-objects 9) ;;
      novel/flat | novel/spread) count=(--num-objects 8) ;;
    esac
    "$bin" generate --objects "configs/objects/$set.json" --config "configs/corpus/$style.json" \
      "${count[@]}" --scenes 20 --seed "$seed" --samples-per-scene 6 \
      --out "data/test/$set-$style" --quiet > /dev/null
  done
done
echo "| model | tested on | samples | C precision | C recall | C IoU |"
echo "|---|---|---|---|---|---|"
for m in lite half; do
  for t in data/test/*/; do
    t=${t%/}
    name=$(basename "$t")
    out=$("$bin" evaluate --model "runs/$m/best.model" --data "$t" --json "runs/$m/eval-$name.json")
    read -r p r i <<<"$(echo "$out" | grep "^mean over samples" | awk '{print $4, $5, $6}')"
    n=$(echo "$out" | head -1 | awk '{print $2}')
    echo "| $m | $name | $n | $p | $r | $i |"
  done
done
if [ "$continue_min" != 0 ]; then
  run=runs/default
  resume=()
  [ -f "$run/checkpoint.pt" ] && resume=(--resume)
  mkdir -p "$run"
  "$bin" train "${data[@]}" --run "$run" --init runs/half/best.model --preset lite --width 0.5 \
    --batch 8 --lr 5e-4 --lr-late 1e-4 --lr-drop-epoch 1000 --epochs 1000 \
    --max-minutes "$continue_min" --lr-drop-fraction 0.6 --samples-per-epoch 2500 \
    --val-fraction 0.05 --noise default --seed 2 --threads 2 --quiet "${resume[@]}" \
    > "$run.log" 2>&1
  for t in data/test/*/; do
    t=${t%/}
    "$bin" evaluate --model "$run/last.model" --data "$t" --samples 60 --seed 1 --threads 1 \
      --json "$run/eval-$(basename "$t").json" > /dev/null
  done
fi
