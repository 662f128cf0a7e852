#!/usr/bin/env bash
# The README's test command: install dependencies, build, run the whole test suite; then the
# sanitizer build (AddressSanitizer + UBSan + LeakSanitizer) runs the unit and fuzz tests
# (scripts/test_sanitizers.sh; SHELFPICK_SANITIZERS=0 skips it for a quick local run).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
(cd build && ctest --output-on-failure -j"$(nproc)")
if [ "${SHELFPICK_SANITIZERS:-1}" != 0 ]; then
  bash scripts/test_sanitizers.sh
fi
