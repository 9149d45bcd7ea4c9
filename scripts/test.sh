#!/usr/bin/env bash
# Sets everything up, then runs every C test (ctest) and every Python test (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
PYTHON=${PYTHON:-python3}
echo "[test] C tests (ctest)"
ctest --test-dir build/c --output-on-failure
echo "[test] C tests under AddressSanitizer + UndefinedBehaviorSanitizer (build/asan)"
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=Asan -DTURB_BUILD_BENCH=OFF >/dev/null
cmake --build build/asan
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
  ctest --test-dir build/asan --output-on-failure
echo "[test] Python tests (pytest)"
"$PYTHON" -m pytest -q tests/python "$@"
