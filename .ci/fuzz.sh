#!/usr/bin/env bash
# Bounded libFuzzer run over every fuzz target in tests/fuzz (results in
# docs/reliability.md). Builds with clang-14 (Debian: clang-14, libclang-rt-14-dev) in
# $FUZZ_DIR (default build-fuzz) with -DMPR_BUILD_FUZZERS=ON and the libraries instrumented
# (-fsanitize=fuzzer-no-link,address,undefined), then runs each target for $FUZZ_SECONDS
# (default 45) on a copy of its committed seed corpus (tests/fuzz/corpus/<target>/). New
# inputs stay in $FUZZ_DIR/corpus-work/<target>; a crash leaves crash-*/leak-*/timeout-* files
# in $FUZZ_DIR/artifacts/ and fails the run. Add every crash input to the committed corpus: the
# ctest case fuzz_replay:<target> then replays it in every normal build.
#   .ci/fuzz.sh [target...]      (default: all six)
set -euo pipefail
cd "$(dirname "$0")/.."
FUZZ_DIR=${FUZZ_DIR:-build-fuzz}
FUZZ_SECONDS=${FUZZ_SECONDS:-45}
JOBS=${JOBS:-$(nproc)}
TARGETS=("$@")
if [ ${#TARGETS[@]} -eq 0 ]; then
  TARGETS=(fuzz_map_loader fuzz_manifest fuzz_openmpr fuzz_gnss_csv fuzz_ground_truth fuzz_config)
fi
CC=${CC:-clang-14}
CXX=${CXX:-clang++-14}
command -v "$CXX" >/dev/null || { echo "error: $CXX not found (apt-get install clang-14 libclang-rt-14-dev)" >&2; exit 1; }

cmake -S . -B "$FUZZ_DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_C_COMPILER="$CC" -DCMAKE_CXX_COMPILER="$CXX" \
      -DCMAKE_C_FLAGS="-fsanitize=fuzzer-no-link" -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link" \
      -DMPR_SANITIZE="address;undefined" -DMPR_BUILD_FUZZERS=ON \
      -DMPR_BUILD_TESTS=OFF -DMPR_BUILD_BENCHMARKS=OFF
cmake --build "$FUZZ_DIR" -j"$JOBS" --target "${TARGETS[@]}"

# fast_unwind_on_malloc=0: full allocation stacks through libraries built without frame
# pointers (HDF5), so that the one narrow suppression in tests/lsan_suppressions.txt matches.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:fast_unwind_on_malloc=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
# Leaks inside Debian libraries we cannot free (each one documented there).
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/lsan_suppressions.txt:print_suppressions=0}
# Real maps are ~60-110 KB (HDF5 object headers and chunk indices); text inputs stay small.
max_len_for() { if [ "$1" = fuzz_map_loader ]; then echo 131072; else echo 8192; fi; }
mkdir -p "$FUZZ_DIR/artifacts"
status=0
summary=()
for t in "${TARGETS[@]}"; do
  work="$FUZZ_DIR/corpus-work/$t"
  mkdir -p "$work"
  cp -n tests/fuzz/corpus/"$t"/* "$work"/ 2>/dev/null || true
  log="$FUZZ_DIR/$t.log"
  echo "== $t: ${FUZZ_SECONDS}s"
  set +e
  "$FUZZ_DIR/tests/fuzz/$t" -max_total_time="$FUZZ_SECONDS" -max_len="$(max_len_for "$t")" -timeout=20 \
      -rss_limit_mb=4096 -print_final_stats=1 -artifact_prefix="$FUZZ_DIR/artifacts/$t-" \
      "$work" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo "?")
  n=$(find "$work" -type f | wc -l)
  line="$t: exit $rc, $execs executions, coverage $cov edges, corpus $n files"
  summary+=("$line")
  if [ $rc -ne 0 ]; then
    status=1
    tail -40 "$log"
  fi
done
echo "== fuzz summary (${FUZZ_SECONDS}s per target)"
printf '%s\n' "${summary[@]}"
ls "$FUZZ_DIR"/artifacts/ 2>/dev/null | sed 's/^/artifact: /'
exit $status
