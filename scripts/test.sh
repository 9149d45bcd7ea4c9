#!/usr/bin/env bash
# Sets everything up, then runs every C test (ctest) and every Python test (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
PYTHON=${PYTHON:-python3}
echo "[test] C tests (ctest)"
ctest --test-dir build/c --output-on-failure
echo "[test] Python tests (pytest)"
"$PYTHON" -m pytest -q tests/python "$@"
