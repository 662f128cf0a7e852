#!/usr/bin/env bash
# One run, one machine: shelfpick's C++ network (fp32 and bf16 autocast) against PyTorch eager
# fp32 (bench/torch_reference.py, the same architecture), same preset and batch; prints the
# ratios the issue tracker asks for. Needs Debian's python3-torch and python3-torchvision (only
# for this comparison, not for the project).
# Usage: bash bench/compare_torch.sh [seconds-per-figure (10)] [preset (lite)] [threads (all)]
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER=${1:-10}
PRESET=${2:-lite}
THREADS=${3:-0}
py_threads=$THREADS
[ "$py_threads" -gt 0 ] || py_threads=$(nproc)
cpp=$(build/shelfpick_bench_model "$SECONDS_PER" "$THREADS" "$PRESET" fp32,bf16)
py=$(/usr/bin/python3 bench/torch_reference.py "$SECONDS_PER" "$py_threads" "$PRESET" 2>&1)
echo "$cpp"
echo "$py"
echo "$cpp" "$py" | awk -v preset="$PRESET" '
  $1 == preset && ($2 == "fp32" || $2 == "bf16") { train[$2, $4] = $5; infer[$2, $4] = $7; next }
  $1 == preset && NF == 5 { torch_train[$3] = $4; torch_infer[$3] = $5 }
  END {
    for (b = 1; b <= 8; b += 7) {
      if (!((("bf16", b) in train) && (b in torch_train))) continue
      printf "batch %d: C++ bf16 train / PyTorch fp32 train = %.2f x (target >= 1.4)\n", b,
             train["bf16", b] / torch_train[b]
      printf "batch %d: C++ fp32 train / PyTorch fp32 train = %.2f x\n", b,
             train["fp32", b] / torch_train[b]
      printf "batch %d: C++ bf16 inference / C++ fp32 inference = %.2f x (target >= 1.2)\n", b,
             infer["bf16", b] / infer["fp32", b]
    }
  }'
