#!/usr/bin/env bash
# The README's main command: install, build, and run the demo: a new random shelf pile, a plan
# with the shipped model, the action executed in the physics simulator, a picture report.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
./build/shelfpick demo --out "${1:-demo-report}"
