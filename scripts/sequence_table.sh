#!/usr/bin/env bash
# Issue 20's tables (docs/benchmarks.md, "Sequences") on pile seeds never used for training or
# tuning (8000000..8000199); the settings were tried on 2000000..2000199 only. Issue 32 added the
# look-ahead by simulation (--predict simulate) and the verify policy (tried on 8800000..).
# SEED=N: first pile seed; OUT=DIR: where the JSON goes; ONLY=REGEX: only the runs so named;
# TRIALS=N: episodes per run (200).
cd "$(dirname "$0")/.."
B=build/shelfpick
O=configs/objects
out=${OUT:-runs/sequences}
mkdir -p $out
run() {  # name, then trial's arguments
  local name=$1
  shift
  if [[ -n "${ONLY:-}" && ! "$name" =~ ${ONLY} ]]; then return; fi
  echo "=== $name"
  $B trial --trials ${TRIALS:-200} --seed ${SEED:-8000000} --quiet --json $out/$name.json "$@" | grep -v '^  '
}
for p in network greedy random oracle; do
  run retrieve-various-$p --objects $O/various.json --count 5 --mode retrieve --policy $p
done
run retrieve-various-network-stop --objects $O/various.json --count 5 --mode retrieve --policy network --stop-on-block
for set in same various novel; do
  for p in network random oracle; do
    run empty-$set-$p --objects $O/$set.json --count 5 --mode empty --policy $p
  done
done
run empty-various-network-stop --objects $O/various.json --count 5 --mode empty --policy network --stop-on-block
run empty-various-lookahead --objects $O/various.json --count 5 --mode empty --policy lookahead
# (The oracle on 10 boxes is left out: its depth-first search spends up to 300 simulations per
# decision on 10-box piles, about 55 min for 200 episodes on 2 cores; docs/benchmarks.md has it
# on 20: the same command with --policy oracle --trials 20.)
for p in network random; do
  run empty-same10-$p --objects $O/same.json --count 10 --config configs/piles/spread-100mm.json --mode empty --policy $p
done
# Issue 32: the simulated look-ahead and the verified planner.
run retrieve-various-network-simulate --objects $O/various.json --count 5 --mode retrieve --policy network --predict simulate
run retrieve-various-verify --objects $O/various.json --count 5 --mode retrieve --policy verify
run empty-various-lookahead-simulate --objects $O/various.json --count 5 --mode empty --policy lookahead --predict simulate
run empty-various-verify --objects $O/various.json --count 5 --mode empty --policy verify
run empty-same10-verify --objects $O/same.json --count 10 --config configs/piles/spread-100mm.json --mode empty --policy verify
echo done
