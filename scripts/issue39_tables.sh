#!/usr/bin/env bash
# Issue 39's tables (docs/benchmarks.md, "Issue 39"): fresh pile seeds 9500000.. (the
# verification's settings were tried on 8800000.., the feasibility modes on 7000000..), 200
# trials per cell; the network, the verified planner and the oracle, then the sequences.
# Resumable: runs whose JSON exists in OUT are not repeated.
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/issue39}
SEED=9500000 POLICIES='^(network \(default|verify \(default|oracle)' \
  CONDITIONS='^(5 same|5 various|5 novel|10 same|5 various, target)$' \
  bash scripts/trial_table.sh "${TRIALS:-200}" 2 "$out/trials"
SEED=9500000 POLICIES='or-pull' CONDITIONS='^(5 various, target|10 same)$' \
  bash scripts/trial_table.sh "${TRIALS:-200}" 2 "$out/trials"
SEED=9500000 OUT=$out/sequences TRIALS=${SEQ_TRIALS:-100} \
  ONLY='^(retrieve-various-(network|network-simulate|verify|oracle)|empty-various-(lookahead|lookahead-simulate|network|verify|oracle)|empty-same10-(network|verify))$' \
  bash scripts/sequence_table.sh
