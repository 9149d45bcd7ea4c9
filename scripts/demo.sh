#!/usr/bin/env bash
# Sets everything up, then runs the main job on the built-in example.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
PYTHON=${PYTHON:-python3}
OUT=${1:-demo-out}
echo "[demo] rendering the built-in example into $OUT/"
"$PYTHON" -m turb demo -o "$OUT"
