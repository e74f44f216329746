#!/usr/bin/env bash
# Sanitizer runs (results in docs/reliability.md):
#  1. the whole ctest suite built with AddressSanitizer + UndefinedBehaviorSanitizer
#     (-DMPR_SANITIZE="address;undefined", build dir $ASAN_DIR, default build-asan);
#  2. the matcher concurrency test and the ParallelFor tests built with ThreadSanitizer
#     ($TSAN_DIR, default build-tsan).
# Any sanitizer report fails the run (halt_on_error / abort). Usage:
#   .ci/sanitize.sh [asan|tsan|all]        (default all)
# Env: JOBS (default nproc), CTEST_ARGS (extra ctest arguments, e.g. "-R map").
set -euo pipefail
cd "$(dirname "$0")/.."
WHAT=${1:-all}
JOBS=${JOBS:-$(nproc)}
ASAN_DIR=${ASAN_DIR:-build-asan}
TSAN_DIR=${TSAN_DIR:-build-tsan}
# -O1 with line tables: readable sanitizer stacks, shorter builds than -O2 -g (CI time).
SAN_FLAGS=${SAN_FLAGS:--O1 -g1}

# Leak checking is on; HDF5/OpenCV keep a few process-lifetime allocations that LSan does not
# report as leaks (reachable), so no suppressions are needed.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:halt_on_error=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
# Leaks inside Debian libraries we cannot free (each one documented there).
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/lsan_suppressions.txt:print_suppressions=0}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1}

if [ "$WHAT" = asan ] || [ "$WHAT" = all ]; then
  echo "== ASan+UBSan: configure and build $ASAN_DIR"
  cmake -S . -B "$ASAN_DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMPR_SANITIZE="address;undefined" \
        -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" -DCMAKE_C_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" \
        -DMPR_BUILD_BENCHMARKS=OFF
  cmake --build "$ASAN_DIR" -j"$JOBS"
  echo "== ASan+UBSan: ctest"
  # shellcheck disable=SC2086
  ctest --test-dir "$ASAN_DIR" --output-on-failure -j"$JOBS" ${CTEST_ARGS:-}
fi

if [ "$WHAT" = tsan ] || [ "$WHAT" = all ]; then
  echo "== TSan: configure and build $TSAN_DIR (concurrency test)"
  cmake -S . -B "$TSAN_DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMPR_SANITIZE=thread \
        -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" -DCMAKE_C_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" \
        -DMPR_BUILD_BENCHMARKS=OFF -DMPR_BUILD_TOOLS=OFF
  cmake --build "$TSAN_DIR" -j"$JOBS" --target mpr_match_concurrency_tests \
        mpr_match_descriptors_tests
  echo "== TSan: mpr_match_concurrency_tests (matchers sharing one map view)"
  "$TSAN_DIR/tests/match/mpr_match_concurrency_tests"
  echo "== TSan: ParallelFor (the thread pool of the builder, evaluations and tuner)"
  "$TSAN_DIR/tests/match/mpr_match_descriptors_tests" "[parallel]"
fi
