#!/usr/bin/env bash
# The maps and matcher decisions of two fixed recipes stay what they were when the expected
# digests were recorded (tests/tools/expected/*.digest, written by map_digest.py from a build of
# the code before the library folders were reorganised): descriptors, coordinates, grid index,
# segments, vocabulary, matcher parameters and every query's decision. A change in any of them
# is a behaviour change and fails here; re-record a digest only for an intended change.
#   $1 tools dir
source "$(dirname "$0")/lib.sh"
BIN="$1"
HERE="$(cd "$(dirname "$0")" && pwd)"
EX="$HERE/../../examples/nordland"

check() {  # check NAME MAP RESULTS
  $PY "$HERE/map_digest.py" "$2" --results "$3" >"$TMP/$1.digest"
  diff -u "$HERE/expected/$1.digest" "$TMP/$1.digest" >&2 || fail "$1: map or decisions changed"
}

# 1. The bundled example route (always present): GIST + LDB, GNSS-gated matching.
"$BIN/mapimport" --images "$EX/summer.txt" --gnss "$EX/gps_summer.csv" --name summer \
  -o "$TMP/summer.csv" 2>/dev/null
"$BIN/mapimport" --images "$EX/winter.txt" --gnss "$EX/gps_winter.csv" --name winter \
  --gnss-noise-m 10 --noise-seed 7 --noise-correlation-s 60 --frame-interval-s 10 \
  -o "$TMP/winter.csv" 2>/dev/null
"$BIN/mapbuild" --traversal "$TMP/summer.csv" -o "$TMP/nordland.h5" --channels gist/color,ldb/color \
  --image-size 64x32 --gist-internal-width 64 --gist-internal-height 32 --gnss-radius-m 500 \
  2>/dev/null
"$BIN/mapmatch" --map "$TMP/nordland.h5" --query "$TMP/winter.csv" --decision paper \
  --output "$TMP/nordland.jsonl" 2>/dev/null
check nordland_gist_ldb "$TMP/nordland.h5" "$TMP/nordland.jsonl"

# 2. Gardens Point (real data): GIST + LDB + ORB bag of words with a trained vocabulary.
GP="$DATA/gardens_point"
need_dataset "$GP/day_left.txt" "$GP/day_right.txt"
"$BIN/mapbuild" --traversal "$GP/day_left.txt" -o "$TMP/gp.h5" \
  --channels gist/color,ldb/color,bow/color --vocab-branching 8 --vocab-depth 3 --threads 1 \
  2>/dev/null
"$BIN/mapmatch" --map "$TMP/gp.h5" --query "$GP/day_right.txt" --decision paper \
  --output "$TMP/gp.jsonl" 2>/dev/null
check gardens_point_gist_ldb_bow "$TMP/gp.h5" "$TMP/gp.jsonl"
echo "OK: maps and decisions equal the recorded digests"
