#!/usr/bin/env bash
# Issue 47's tables (docs/benchmarks.md, "The picture of the pile"): fresh pile seeds
# 9700000.. that no rule or model was tuned on (the fit, the tilt prior and the hidden boxes were
# tried on 9100000..). First the picture against the truth (shelfpick_bench_picture: every pile
# style with the true mask and the planner's own segmentation, before = the estimate of issue 39
# (no fit, no hidden boxes, the fixed spread) and after = the defaults; verdict agreement with
# its 1 mm ceiling in 5 various and 10 same; the object set unknown), then the closed loop
# (the default policy and the oracle, TRIALS per cell; run first) and the verified sequences
# (SEQ_TRIALS each).
# Resumable: a table whose output exists in OUT is not run again.
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/issue47}
B=build
mkdir -p "$out/picture"
before=$out/before.json
echo '{"verify": {"fit": false, "hidden_boxes": false, "spread": "fixed"}}' > "$before"
picture() {  # name, then the benchmark's arguments
  local f=$out/picture/$1.txt
  shift
  if [ ! -s "$f" ]; then
    "$B/shelfpick_bench_picture" "$@" > "$f.tmp" && mv "$f.tmp" "$f"
  fi
  echo "== $(basename "$f" .txt)"
  cat "$f"
}
SEED=9700000 POLICIES='^(verify \(default|oracle)' \
  CONDITIONS='^(5 same|5 various|5 novel|10 same|5 various, target)$' \
  bash scripts/trial_table.sh "${TRIALS:-200}" 2 "$out/trials"
for style in flat spread upright leaning books mixed; do
  n=5
  [ "$style" = spread ] && n=10
  for mask in true own; do
    picture "$style-$mask-after" "${PILES:-10}" 9700000 various $n $style $mask - known 0
    picture "$style-$mask-before" "${PILES:-10}" 9700000 various $n $style $mask "$before" known 0
  done
done
for cfg in after before; do
  c=-
  [ $cfg = before ] && c=$before
  picture "agreement-various5-$cfg" 20 9710000 various 5 flat own $c known 4
  picture "agreement-same10-$cfg" 10 9720000 same 10 spread own $c known 4
  picture "unknown-various5-$cfg" 10 9730000 various 5 flat own $c unknown 0
done
SEED=9700000 OUT=$out/sequences TRIALS=${SEQ_TRIALS:-100} \
  ONLY='^(retrieve-various-verify|empty-various-verify)$' \
  bash scripts/sequence_table.sh
