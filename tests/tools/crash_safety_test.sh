#!/usr/bin/env bash
# Crash safety of the map writers: mapbuild, mapvocab, mapmerge and maptrim are killed
# at seeded random moments. After every SIGKILL the output name either does not exist or holds
# a complete map that passes `mapinfo --validate` (an older complete map stays intact until the
# new one replaces it); the inputs' checksums never change. After every SIGINT no temporary file
# ("<dir>/.<name>.tmp-<pid>-<n>") is left and the output name is as after a SIGKILL.
# Inputs: real Gardens Point images (24 frames of day_left).
#   crash_safety_test.sh TOOLS_DIR [ITERATIONS=3] [SEED=8]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
ITER=${2:-3}
RANDOM=${3:-8}
DATA=$DATA/gardens_point
need_dataset "$DATA/day_left.txt"
T=$TMP

# 24 frames, absolute paths.
head -24 "$DATA/day_left.txt" | sed "s|^|$DATA/|" > "$T/list.txt"
sha_inputs() { sha256sum "$T/list.txt" $(cat "$T/list.txt") | sha256sum | cut -d' ' -f1; }
BEFORE=$(sha_inputs)

BUILD_WITH=(--traversal "$T/list.txt" --channels gist/color,ldb/color,bow/color
            --image-size 160x120 --threads 2 -q)  # and a vocabulary: trained or given
BUILD=("${BUILD_WITH[@]}" --vocab-branching 4 --vocab-depth 2)

# Reference outputs (and their durations in ms).
now_ms() { date +%s%3N; }
t0=$(now_ms)
"$TOOLS/mapbuild" "${BUILD[@]}" -o "$T/ref.h5" || fail "reference mapbuild failed"
BUILD_MS=$(( $(now_ms) - t0 ))
"$TOOLS/mapinfo" --validate "$T/ref.h5" >/dev/null || fail "reference map does not validate"
t0=$(now_ms)
"$TOOLS/mapvocab" --traversal "$T/list.txt" -o "$T/ref_vocab.h5" --branching 4 --depth 2 -q \
  || fail "reference mapvocab failed"
VOCAB_MS=$(( $(now_ms) - t0 ))
cp "$T/ref.h5" "$T/a.h5"
"$TOOLS/maptrim" "$T/ref.h5" -o "$T/b.h5" --frames 0:11 >/dev/null || fail "reference maptrim failed"
t0=$(now_ms)
"$TOOLS/mapmerge" "$T/a.h5" "$T/b.h5" -o "$T/ref_merged.h5" --prefix-ids >/dev/null \
  || fail "reference mapmerge failed"
MERGE_MS=$(( $(now_ms) - t0 ))
t0=$(now_ms)
"$TOOLS/maptrim" "$T/ref.h5" -o "$T/ref_trim.h5" --frames 2:20 >/dev/null || fail "reference maptrim failed"
TRIM_MS=$(( $(now_ms) - t0 ))
INPUT_MAPS_SHA=$(sha256sum "$T/a.h5" "$T/b.h5" "$T/ref.h5" | sha256sum | cut -d' ' -f1)
echo "durations: mapbuild ${BUILD_MS} ms, mapvocab ${VOCAB_MS} ms, mapmerge ${MERGE_MS} ms, maptrim ${TRIM_MS} ms"

# check_output KIND OUT: the output name holds nothing or a complete, valid file.
check_output() {
  local kind=$1 out=$2
  [ -e "$out" ] || return 0
  if [ "$kind" = vocab ]; then
    # A vocabulary file is complete iff mapbuild accepts it.
    "$TOOLS/mapbuild" "${BUILD_WITH[@]}" --vocabulary "$out" -o "$T/check.h5" >/dev/null 2>&1 \
      || fail "$out exists but is not a readable vocabulary"
    rm -f "$T/check.h5"
  else
    "$TOOLS/mapinfo" --validate "$out" >/dev/null 2>&1 || fail "$out exists but does not validate"
  fi
}

# run_killed NAME KIND SIGNAL MAX_MS OUT CMD...: start CMD, send SIGNAL after a seeded random
# delay in [0, 1.2 MAX_MS], check the output and temporary files.
KILLS=0
run_killed() {
  local name=$1 kind=$2 sig=$3 max_ms=$4 out=$5
  shift 5
  local dir base delay_ms pid rc
  dir=$(dirname "$out")
  base=$(basename "$out")
  delay_ms=$(( (RANDOM * 32768 + RANDOM) % (max_ms * 12 / 10 + 1) ))
  # Job control on while it starts: a background job of a script otherwise starts with SIGINT
  # ignored, and the tools keep a signal they were started ignoring ignored (as nohup expects).
  set -m
  "$@" >/dev/null 2>&1 &
  pid=$!
  set +m
  sleep "$(awk -v ms="$delay_ms" 'BEGIN { printf "%.3f", ms / 1000 }')"
  kill -"$sig" "$pid" 2>/dev/null || true
  set +e
  wait "$pid"
  rc=$?
  set -e
  echo "$name: $sig after ${delay_ms} ms -> exit $rc, output $( [ -e "$out" ] && echo present || echo absent)"
  check_output "$kind" "$out"
  if [ "$sig" = INT ]; then
    if [ $rc -ne 0 ] && [ $rc -ne 130 ]; then fail "$name: SIGINT gave exit $rc (expected 0 or 130)"; fi
    if ls -a "$dir" | grep -q "^\.$base\.tmp-"; then
      fail "$name: SIGINT left a temporary file: $(ls -a "$dir" | grep "^\.$base\.tmp-")"
    fi
  fi
  # SIGKILL cannot be caught: a leftover temporary file is allowed but must never be the output.
  rm -f "$dir/.$base.tmp-"*
  KILLS=$((KILLS + 1))
}

for i in $(seq 1 "$ITER"); do
  for sig in KILL INT; do
    # Fresh output name, and an existing complete output that must survive until replaced.
    rm -f "$T/out.h5"
    run_killed "mapbuild#$i" map "$sig" "$BUILD_MS" "$T/out.h5" \
      "$TOOLS/mapbuild" "${BUILD[@]}" -o "$T/out.h5"
    cp "$T/ref_trim.h5" "$T/out.h5"
    run_killed "mapbuild-over-existing#$i" map "$sig" "$BUILD_MS" "$T/out.h5" \
      "$TOOLS/mapbuild" "${BUILD[@]}" -o "$T/out.h5"
    if ! cmp -s "$T/out.h5" "$T/ref_trim.h5"; then
      # Replaced: it must then be the complete new map (same content as the reference build).
      "$TOOLS/mapinfo" "$T/out.h5" | grep -q "frames: *24\|24 frames" \
        || fail "mapbuild over an existing map left neither the old nor a complete new map"
    fi
    rm -f "$T/vocab.h5"
    run_killed "mapvocab#$i" vocab "$sig" "$VOCAB_MS" "$T/vocab.h5" \
      "$TOOLS/mapvocab" --traversal "$T/list.txt" -o "$T/vocab.h5" --branching 4 --depth 2 -q
    rm -f "$T/merged.h5"
    run_killed "mapmerge#$i" map "$sig" "$MERGE_MS" "$T/merged.h5" \
      "$TOOLS/mapmerge" "$T/a.h5" "$T/b.h5" -o "$T/merged.h5" --prefix-ids
    rm -f "$T/trim.h5"
    run_killed "maptrim#$i" map "$sig" "$TRIM_MS" "$T/trim.h5" \
      "$TOOLS/maptrim" "$T/ref.h5" -o "$T/trim.h5" --frames 2:20
  done
done

[ "$(sha_inputs)" = "$BEFORE" ] || fail "input images or list changed"
[ "$(sha256sum "$T/a.h5" "$T/b.h5" "$T/ref.h5" | sha256sum | cut -d' ' -f1)" = "$INPUT_MAPS_SHA" ] \
  || fail "input maps of mapmerge/maptrim changed"
echo "crash safety: $KILLS kills, outputs always absent or complete, inputs unchanged"
