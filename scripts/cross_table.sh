#!/usr/bin/env bash
# The paper's cross-table, reproducibly: lite models trained on `same` and `various`
# (420 scenes each, about 15,000 samples), each evaluated on `same`, `various` and `novel` test
# sets generated with a seed never used for training. Every step resumes if interrupted.
# Usage: bash scripts/cross_table.sh [EPOCHS (8)]   (about 1 hour per model on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
epochs=${1:-8}
bin=build/shelfpick
train_flags="--preset lite --batch 8 --lr 1e-3 --lr-late 1e-4 --lr-drop-epoch 6 --noise default --seed 1 --quiet"
$bin generate --objects configs/objects/various.json --scenes 420 --out data/various --seed 1 --quiet
$bin generate --objects configs/objects/same.json --scenes 420 --out data/same --seed 2 --quiet
for s in various same novel; do
  $bin generate --objects configs/objects/$s.json --scenes 30 --out data/test-$s --seed 1001 --quiet
done
for m in various same; do
  run=runs/lite-$m
  if [ -f $run/checkpoint.pt ]; then resume=--resume; else resume=; fi
  $bin train --data data/$m --run $run --epochs "$epochs" $train_flags $resume
done
echo "| trained on | tested on | precision | recall | IoU | samples |"
echo "|---|---|---|---|---|---|"
for m in same various; do
  for t in same various novel; do
    out=$($bin evaluate --model runs/lite-$m/best.model --data data/test-$t --json runs/lite-$m/eval-$t.json)
    line=$(echo "$out" | grep "^mean over samples")
    read -r p r i <<<"$(echo "$line" | awk '{print $4, $5, $6}')"
    n=$(echo "$out" | head -1 | awk '{print $2}')
    echo "| $m | $t | $p | $r | $i | $n |"
  done
done
