#!/usr/bin/env bash
# Issue 20's tables (docs/benchmarks.md, "Sequences") on pile seeds never used for training or tuning (8000000..8000199).
cd "$(dirname "$0")/.."
B=build/shelfpick
O=configs/objects
out=runs/sequences
mkdir -p $out
for p in network greedy random oracle; do
  $B trial --objects $O/various.json --count 5 --mode retrieve --policy $p --trials 200 --seed 8000000 --quiet --json $out/retrieve-various-$p.json
done
for set in same various novel; do
  for p in network random; do
    $B trial --objects $O/$set.json --count 5 --mode empty --policy $p --trials 200 --seed 8000000 --quiet --json $out/empty-$set-$p.json
  done
done
$B trial --objects $O/same.json --count 10 --config configs/piles/spread-100mm.json --mode empty --policy network --trials 200 --seed 8000000 --quiet --json $out/empty-same10-network.json
$B trial --objects $O/various.json --count 5 --mode empty --policy oracle --trials 200 --seed 8000000 --quiet --json $out/empty-various-oracle.json
echo done
