#!/usr/bin/env bash
# Runs every benchmark in one go and writes bench/results.md (asserts nothing).
#   QUICK=1 bench/run.sh   # smaller sizes, ~1 minute
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
SIZES=${SIZES:-256,512,1024}
[ "${QUICK:-0}" = 1 ] && SIZES=256,512
out=bench/results.md
tmp=$(mktemp)
{
  echo "# libturb benchmark results"
  echo
  echo "Run $(date -u '+%Y-%m-%d %H:%M UTC') on $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')."
  echo "$(cc --version | head -1); $("$PYTHON" --version); OpenCL: $(clinfo -l 2>/dev/null | tr -s ' ' | tr '\n' ' ')"
  echo "Load average at start: $(cut -d' ' -f1-3 /proc/loadavg) (shared machine: compare ratios, not absolute times)."
  echo
  echo "## Field synthesis (bench/bench_field.py)"
  echo
  "$PYTHON" bench/bench_field.py --sizes "$SIZES"
  echo
  echo "## Correlation tables and spectrum (bench/bench_tables.c)"
  echo
  echo '```'
  build/c/bench_tables
  echo '```'
  echo
  echo "## Speed against error (bench/speed_vs_error.py)"
  echo
  "$PYTHON" bench/speed_vs_error.py --sizes "${SIZES%%,*},${SIZES##*,}"
  echo
  echo "## Video mode (bench/bench_video.py)"
  echo
  "$PYTHON" bench/bench_video.py --sizes "${SIZES##*,}" --frames 10
  echo
  echo "## Warp (bench/bench_warp.py)"
  echo
  "$PYTHON" bench/bench_warp.py
} > "$tmp" 2> >(grep -v "warnings generated" >&2)
mv "$tmp" "$out"
echo "wrote $out"
