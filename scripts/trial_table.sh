#!/usr/bin/env bash
# The closed-loop results table (README, docs/benchmarks.md): every condition x policy, TRIALS trials each, run
# with WORKERS parallel trials; prints a Markdown table and keeps each run's JSON in OUT.
# Usage: scripts/trial_table.sh [TRIALS (200)] [WORKERS (all cores)] [OUT (runs/trials)]
# OUT/report/report.md collects every cell (table, bar chart, example trials).
# POLICIES=REGEX limits the columns (e.g. POLICIES='random|oracle'); runs whose JSON exists in
# OUT are not repeated. SEED=N starts every cell's piles at seed N (default: trial's 1000000).
# CONDITIONS=REGEX limits the rows (e.g. CONDITIONS='10 same').
set -euo pipefail
cd "$(dirname "$0")/.."
trials=${1:-200}
workers=${2:-0}
out=${3:-runs/trials}
bin=${SHELFPICK:-build/shelfpick}
mkdir -p "$out"
conditions=(
  "5 same|--objects configs/objects/same.json --count 5"
  "5 various|--objects configs/objects/various.json --count 5"
  "5 novel|--objects configs/objects/novel.json --count 5"
  "10 same|--objects configs/objects/same.json --count 10 --config configs/piles/spread-100mm.json"
  "5 various, target|--objects configs/objects/various.json --count 5 --mode target"
  "5 various upright|--objects configs/objects/various.json --count 5 --pile-style upright"
  "5 various leaning|--objects configs/objects/various.json --count 5 --pile-style leaning"
)
policies=(
  "network (default model)|--policy network --model models/default/best.model"
  "verify (default model)|--policy verify --model models/default/best.model"
  "verify, or-pull feasibility|--policy verify --model models/default/best.model --planner-config configs/planner/verify-or-pull.json"
  "network, learned segmenter|--policy network --model models/default/best.model --planner-config configs/planner/learned.json"
  "network (various model)|--policy network --model models/lite-various/best.model"
  "network (same model)|--policy network --model models/lite-same/best.model"
  "nosupport (default model)|--policy nosupport --model models/default/best.model"
  "nosupport (various model)|--policy nosupport --model models/lite-various/best.model"
  "random|--policy random"
  "heuristic|--policy heuristic"
  "oracle|--policy oracle"
)
selected=()
for c in "${conditions[@]}"; do
  if [[ -z "${CONDITIONS:-}" || "${c%%|*}" =~ ${CONDITIONS} ]]; then selected+=("$c"); fi
done
conditions=("${selected[@]}")
start=$(date +%s)
header="| condition |"
rule="|---|"
selected=()
for p in "${policies[@]}"; do
  if [[ -z "${POLICIES:-}" || "${p%%|*}" =~ ${POLICIES} ]]; then selected+=("$p"); fi
done
policies=("${selected[@]}")
for p in "${policies[@]}"; do header+=" ${p%%|*} |"; rule+="---|"; done
rows=()
for c in "${conditions[@]}"; do
  name=${c%%|*}
  row="| $name |"
  for p in "${policies[@]}"; do
    key=$(echo "$name ${p%%|*}" | tr -c 'a-z0-9\n' '_')
    if [ ! -f "$out/$key.json" ]; then
      # shellcheck disable=SC2086
      $bin trial ${c#*|} ${p#*|} --trials "$trials" --workers "$workers" --quiet ${SEED:+--seed $SEED} \
        --json "$out/$key.json" --report "$out/report" > "$out/$key.txt"
    fi
    rate=$(sed -n 's/.*"success_rate": \([0-9.e-]*\).*/\1/p' "$out/$key.json")
    lo=$(sed -n '/"wilson95"/{n;s/ *\([0-9.e-]*\).*/\1/p}' "$out/$key.json")
    hi=$(sed -n '/"wilson95"/{n;n;s/ *\([0-9.e-]*\).*/\1/p}' "$out/$key.json")
    row+=$(awk -v r="$rate" -v l="$lo" -v h="$hi" 'BEGIN { printf " %.0f%% [%.0f, %.0f] |", 100*r, 100*l, 100*h }')
    echo "$name / ${p%%|*}: $(grep '^success' "$out/$key.txt")" >&2
  done
  rows+=("$row")
done
echo "$header"
echo "$rule"
printf '%s\n' "${rows[@]}"
echo
echo "$trials trials per cell, success % [95% Wilson interval]; wall time $(( $(date +%s) - start )) s"
