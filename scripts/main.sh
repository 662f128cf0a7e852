#!/usr/bin/env bash
# The README's main command: install, build, generate a small dataset, export previews.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
out=${1:-data/quickstart}
./build/shelfpick generate --objects configs/objects/various.json --scenes 20 --seed 1 --out "$out"
./build/shelfpick export --data "$out" --out "$out/previews" --count 36
echo "previews (E green, S blue, collapse red): $out/previews/*_preview.png"
