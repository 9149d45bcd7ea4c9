#!/usr/bin/env bash
# Sets everything up, then runs every test:
#   1. the C tests (ctest; includes failure injection and a 2000-frame soak),
#   2. the same under AddressSanitizer + UndefinedBehaviorSanitizer (leaks too),
#   3. a subset under valgrind memcheck (tests/valgrind.supp: driver allocations only),
#   4. the libFuzzer target for a bounded time, after replaying tests/fuzz/regressions,
#   5. the Python tests (pytest; property-based tests with hypothesis).
#
#   scripts/test.sh            the CI run (~33 minutes on 2 idle cores: pytest ~21 on two workers, the C stages ~10)
#   scripts/test.sh --quick    the edit-test loop (< 3 minutes on 2 cores): the house checks, the
#                              C tests without the soak, failure injection and thread tests, and
#                              pytest without the tests marked slow; no sanitizers, valgrind or fuzzing
#   scripts/test.sh --long     also: 10,000-frame soak, 10 minutes of fuzzing, the Python fuzz target,
#                              2000 hypothesis examples per property, 8 C tests under valgrind
# Extra arguments go to pytest (e.g. scripts/test.sh --quick -k stream).
set -euo pipefail
cd "$(dirname "$0")/.."
LONG=0
QUICK=0
if [ "${1:-}" = "--long" ]; then LONG=1; shift; fi
if [ "${1:-}" = "--quick" ]; then QUICK=1; shift; fi
scripts/setup.sh
PYTHON=${PYTHON:-python3}
# Tests run one per core: ctest's are separate processes, and pytest's go to JOBS worker
# processes (pytest-xdist), each test file to one worker so that its module fixtures are built
# once. Every check is of its own process (a memory test reads its own subprocess's peak, a
# cold-cache test its own PoCL cache). JOBS=0 runs pytest in one process.
JOBS=${JOBS:-$(nproc)}
PYTEST_JOBS=(-n "$JOBS" --dist loadfile)
[ "$JOBS" = 0 ] && PYTEST_JOBS=() && JOBS=1
say() { printf '\033[1m[test]\033[0m %s\n' "$*"; }

say "house checks (no cycle between the library's objects, file sizes)"
"$PYTHON" scripts/check_layers.py build/c

if [ "$QUICK" = 1 ]; then
  say "C tests, quick (no soak, failure injection or thread tests)"
  ctest --test-dir build/c --output-on-failure -j "$JOBS" -E 'test_soak|test_failures|test_threads'
  say "Python tests, quick (pytest -m 'not slow')"
  "$PYTHON" -m pytest -q "${PYTEST_JOBS[@]}" -m "not slow" tests/python "$@"
  exit 0
fi

say "C tests (ctest)"
if [ "$LONG" = 1 ]; then export TURB_SOAK_FRAMES=10000; fi
ctest --test-dir build/c --output-on-failure -j "$JOBS"

say "C tests under AddressSanitizer + UndefinedBehaviorSanitizer (build/asan)"
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=Asan -DTURB_BUILD_BENCH=OFF >/dev/null
cmake --build build/asan
# The soak is memory-bound under ASan and says nothing new there: run it short.
TURB_SOAK_FRAMES=2000 ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
  ctest --test-dir build/asan --output-on-failure -j "$JOBS"

say "C tests under valgrind memcheck (no definite leaks, no invalid accesses)"
VG_TESTS="test_gamma test_correlation test_exr test_context"
# --long: every C test but the forking failure injection and the soak (hours under valgrind)
[ "$LONG" = 1 ] && VG_TESTS="$VG_TESTS test_warp test_plan test_stream test_threads"
# JOBS at a time; xargs fails (123) if any of them does.
printf '%s\n' $VG_TESTS | xargs -P "$JOBS" -I{} sh -c \
  'valgrind -q --error-exitcode=99 --leak-check=full --errors-for-leak-kinds=definite --show-leak-kinds=definite \
     --suppressions=tests/valgrind.supp "build/c/$1" >/dev/null && echo "  $1: clean"' valgrind-test {}

say "fuzzing (libFuzzer + ASan + UBSan)"
if [ "$LONG" = 1 ]; then scripts/fuzz.sh 600; else scripts/fuzz.sh 60; fi
# the Python layer (lifetimes, indices, channel layouts; hypothesis): --long only
if [ "$LONG" = 1 ]; then "$PYTHON" tests/fuzz/fuzz_python.py 300; fi

say "Python tests (pytest)"
if [ "$LONG" = 1 ]; then export HYPOTHESIS_PROFILE=long; fi
# --durations: the slowest tests are named in every CI log, so the suite's time can be kept in check.
"$PYTHON" -m pytest -q "${PYTEST_JOBS[@]}" --durations=30 tests/python "$@"
