#!/usr/bin/env bash
# The second of the README's two commands (and what CI runs): builds kiln and runs every
# test with ctest, first in a RelWithDebInfo build, then under AddressSanitizer and UBSan.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
jobs=$(nproc)
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build build -j "$jobs"
(cd build && ctest --output-on-failure -j "$jobs" --timeout 900)
if [ "${KILN_SKIP_ASAN:-0}" != 1 ]; then
  cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=Debug -DKILN_SANITIZE=ON
  cmake --build build-asan -j "$jobs"
  # KILN_ASAN=1 lets the heaviest tests shrink their sizes (same assertions)
  (cd build-asan && KILN_ASAN=1 ASAN_OPTIONS=detect_leaks=1 ctest --output-on-failure -j "$jobs" --timeout 1800)
fi
