#!/usr/bin/env bash
# Bounded libFuzzer run of tests/fuzz/fuzz_plan.c (ASan + UBSan, clang).
#   scripts/fuzz.sh [seconds]     default 60; the corpus grows in build/fuzz/corpus
# Every saved finding (crash-*, leak-*, timeout-*) must become a file in
# tests/fuzz/regressions/, which is replayed first on every run (and by
# scripts/test.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_BUDGET=${1:-60}
CC=clang cmake -S . -B build/fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTURB_BUILD_FUZZ=ON \
  -DTURB_BUILD_TESTS=OFF -DTURB_BUILD_BENCH=OFF >/dev/null
cmake --build build/fuzz --target fuzz_plan >/dev/null
mkdir -p build/fuzz/corpus build/fuzz/artifacts
# PoCL and LLVM keep allocations alive to exit; they are not ours (LeakSanitizer
# would report them at the end of the run).
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0}
# regressions first, as plain inputs
if compgen -G "tests/fuzz/regressions/*" >/dev/null; then
  build/fuzz/fuzz_plan -rss_limit_mb=8000 tests/fuzz/regressions/* 2>&1 | grep -E "Executed|ERROR|contract" || true
fi
build/fuzz/fuzz_plan -max_total_time="$SECONDS_BUDGET" -rss_limit_mb=8000 -timeout=300 -max_len=96 -len_control=0 -print_final_stats=1 \
  -artifact_prefix=build/fuzz/artifacts/ build/fuzz/corpus tests/fuzz/regressions 2>&1 |
  grep -vE "warnings generated|^#[0-9]+\s+(NEW|REDUCE|pulse)" | tail -25
