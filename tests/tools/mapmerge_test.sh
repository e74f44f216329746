#!/usr/bin/env bash
# ctest cases for mapmerge: help, merging shards (across UTM zones) back into one build,
# channel mismatches, --common-channels, id clashes, usage and data errors.
# $1 = tools directory, $2 = the test-only make_ops_test_map program.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAKE_MAP="$2"
MAPMERGE="$TOOLS/mapmerge"
MAPINFO="$TOOLS/mapinfo"
GPS="$DATA/nordland_64x32/gps_summer.csv"

# --help documents every option.
help_lists "$MAPMERGE" -- --output --common-channels --prefix-ids --no-join-shards \
  --grid-cell-size-m --json

need_dataset "$GPS"

# One build of two traversals over 1200 real fixes (UTM zone 32 into 33), and its 3 shards as
# `mapbuild --shard K/3` writes them (each in its own zone).
SPEC=(--gps "$GPS" --frames 120 --segments 50 --segments 70 --track-stride 10)
"$MAKE_MAP" "$TMP/full.h5" "${SPEC[@]}"
for k in 1 2 3; do "$MAKE_MAP" "$TMP/shard$k.h5" "${SPEC[@]}" --shard "$k/3"; done
zones=$(for k in 1 2 3; do "$MAPINFO" --json "$TMP/shard$k.h5" | "$PY" -c \
  'import json,sys; print(json.load(sys.stdin)["utm"]["zone"])'; done | sort -u | wc -l)
[[ "$zones" -eq 2 ]] || fail "the shards should lie in two UTM zones"
sha_before=$(sha256sum "$TMP/shard1.h5" "$TMP/shard2.h5" "$TMP/shard3.h5")

"$MAPMERGE" "$TMP/shard1.h5" "$TMP/shard2.h5" "$TMP/shard3.h5" -o "$TMP/merged.h5" >"$TMP/out"
grep -q "merged 3 maps" "$TMP/out" || fail "summary missing"
grep -Eq "frames: +120 in 2 segments \(2 joined" "$TMP/out" || { cat "$TMP/out"; fail "segments"; }
grep -Eq "re-projected" "$TMP/out" || fail "zone line missing"
"$MAPINFO" --validate "$TMP/merged.h5" >/dev/null || fail "merged map does not validate"
same_content "$TMP/merged.h5" "$TMP/full.h5" || fail "merged shards differ from one build"
[[ "$(sha256sum "$TMP/shard1.h5" "$TMP/shard2.h5" "$TMP/shard3.h5")" == "$sha_before" ]] ||
  fail "an input was modified"
# The merge's provenance names every input with its hash.
"$MAPINFO" --json "$TMP/merged.h5" | "$PY" -c '
import json, sys
j = json.load(sys.stdin)
p = j["provenance"][-1]
assert p["tool"] == "mapmerge", p
assert len(p["inputs"]) == 3 and all(len(i["sha256"]) == 64 for i in p["inputs"]), p["inputs"]
assert len(j["provenance"]) == 4
' || fail "merge provenance"
# --json summary.
"$MAPMERGE" "$TMP/shard1.h5" "$TMP/shard2.h5" -o "$TMP/m12.h5" --json >"$TMP/json"
"$PY" -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["frames"] == 80 and j["joined_segments"] == 1, j' \
  "$TMP/json" || fail "--json summary"
# Derived parts of the inputs (the null sample, the ungated-search graphs) describe their own
# frames: the merge drops them and says so, naming the tools that build them again.
"$PY" -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["calibration_dropped"] is False and j["ann_dropped"] == [], j' \
  "$TMP/json" || fail "--json: derived parts dropped from maps without them"
"$TOOLS/mapcalibrate" "$TMP/shard1.h5" -o "$TMP/cal1.h5" >/dev/null 2>&1 || fail "mapcalibrate"
"$TOOLS/mapindex" "$TMP/shard2.h5" -o "$TMP/idx2.h5" >/dev/null 2>&1 || fail "mapindex"
"$MAPMERGE" "$TMP/cal1.h5" "$TMP/idx2.h5" -o "$TMP/derived.h5" >"$TMP/out" ||
  fail "merge of maps with derived parts"
grep -q "dropped:   the inputs' null samples (mapcalibrate" "$TMP/out" || { cat "$TMP/out"; fail "null sample drop not said"; }
grep -q "dropped:   the inputs' ungated-search graphs of .* (mapindex" "$TMP/out" ||
  { cat "$TMP/out"; fail "graph drop not said"; }
"$MAPMERGE" "$TMP/cal1.h5" "$TMP/idx2.h5" -o "$TMP/derived2.h5" --json >"$TMP/json"
"$PY" - "$TMP/json" "$TMP/derived2.h5" <<'EOF' || fail "--json: derived parts dropped"
import json, sys
import h5py
j = json.load(open(sys.argv[1]))
assert j["calibration_dropped"] is True, j
assert j["ann_dropped"] and all(c in j["channels"] for c in j["ann_dropped"]), j
with h5py.File(sys.argv[2], "r") as f:
    assert "calibration" not in f and "ann" not in f, list(f)
EOF
# --no-join-shards keeps the pieces apart.
"$MAPMERGE" "$TMP/shard1.h5" "$TMP/shard2.h5" -o "$TMP/apart.h5" --no-join-shards >"$TMP/out"
grep -Eq "in 3 segments \(0 joined" "$TMP/out" || { cat "$TMP/out"; fail "--no-join-shards"; }
! grep -q "out of order" "$TMP/out" || { cat "$TMP/out"; fail "shards in order called out of order"; }
# A shard left out (a job that failed): merged without its frames, and said.
"$MAPMERGE" "$TMP/shard1.h5" "$TMP/shard3.h5" -o "$TMP/gap.h5" >"$TMP/out" 2>"$TMP/err"
grep -Eq "frames [0-9]+\.\.[0-9]+ of a sharded build of 120 frames are in no input \(a shard missing\?\)" \
  "$TMP/err" || { cat "$TMP/err"; fail "a missing shard not said"; }
"$MAPMERGE" "$TMP/shard1.h5" "$TMP/shard2.h5" "$TMP/shard3.h5" -o "$TMP/all.h5" >"$TMP/out" 2>"$TMP/err"
! grep -q "in no input" "$TMP/err" || { cat "$TMP/err"; fail "a complete set of shards called incomplete"; }
# A trimmed piece of a whole build is a part by choice: merged with a shard, no gap is said.
"$TOOLS/maptrim" "$TMP/full.h5" -o "$TMP/piece.h5" --frames 0:50 >/dev/null
"$MAPMERGE" "$TMP/piece.h5" "$TMP/shard3.h5" -o "$TMP/piece3.h5" >"$TMP/out" 2>"$TMP/err"
! grep -q "in no input" "$TMP/err" || { cat "$TMP/err"; fail "a trimmed piece called a missing shard"; }
# Shards out of order cannot be joined: merged as they are, and said.
"$MAPMERGE" "$TMP/shard3.h5" "$TMP/shard1.h5" "$TMP/shard2.h5" -o "$TMP/wrong.h5" --json \
  >"$TMP/json" 2>"$TMP/err"
grep -q "input #[23] (.*shard[12].h5) holds frames .* which come before frames .* of input #1 (.*shard3.h5): the inputs are out of order" \
  "$TMP/err" || { cat "$TMP/err"; fail "shards out of order not said"; }
"$PY" -c 'import json,sys; j=json.load(open(sys.argv[1])); assert any("out of order" in w for w in j["warnings"]), j' \
  "$TMP/json" || fail "--json warnings"

# Real shards: `mapbuild --shard K/3` on the bundled Nordland example (real images and GPS),
# merged, equal one `mapbuild` of the whole traversal (every dataset outside /provenance).
EXAMPLE="${MPR_SOURCE_DIR:-}/examples/nordland"
if [[ -x "$TOOLS/mapbuild" && -x "$TOOLS/mapimport" && -f "$EXAMPLE/summer.txt" ]]; then
  "$TOOLS/mapimport" --images "$EXAMPLE/summer.txt" --gnss "$EXAMPLE/gps_summer.csv" \
    -o "$TMP/summer.csv" >/dev/null 2>&1
  BUILD=(--traversal "$TMP/summer.csv" --channels gist/color,ldb/color --image-size 64x32 --quiet)
  "$TOOLS/mapbuild" "${BUILD[@]}" --no-calibration -o "$TMP/real_full.h5" >/dev/null  # shards and merges carry no null sample
  for k in 1 2 3; do "$TOOLS/mapbuild" "${BUILD[@]}" --shard "$k/3" -o "$TMP/real$k.h5" >/dev/null; done
  "$MAPMERGE" "$TMP/real1.h5" "$TMP/real2.h5" "$TMP/real3.h5" -o "$TMP/real_merged.h5" >"$TMP/out"
  grep -Eq "frames: +240 in 1 segments \(2 joined" "$TMP/out" || { cat "$TMP/out"; fail "real shards"; }
  same_content "$TMP/real_merged.h5" "$TMP/real_full.h5" || fail "merged real shards differ from one build"
  # A shard built with other matcher defaults: the first input's are kept, and that is said.
  "$TOOLS/mapbuild" "${BUILD[@]}" --shard 3/3 --n-q 5 -o "$TMP/real3b.h5" >/dev/null
  "$MAPMERGE" "$TMP/real1.h5" "$TMP/real2.h5" "$TMP/real3b.h5" -o "$TMP/real_b.h5" >"$TMP/out" 2>"$TMP/err"
  grep -q "input #3 (.*real3b.h5) stores other matcher parameters than input #1 (n_q 10 vs 5)" \
    "$TMP/err" || { cat "$TMP/err"; fail "differing matcher parameters not said"; }
else
  echo "note: mapbuild/mapimport not built or examples missing: real-shard case not run"
fi

# Channel mismatches name the map, the channel and what differs.
OTHER=(--gps "$GPS" --frames 40 --track-offset 700 --source /surveys/other.csv)
"$MAKE_MAP" "$TMP/scales4.h5" "${OTHER[@]}" --gist-scales 4 --id-prefix scales4-
expect_fail 1 "channel 'gist/color' of .*scales4.h5 differs .*params.scales: 3 vs 4" \
  "$MAPMERGE" "$TMP/full.h5" "$TMP/scales4.h5" -o "$TMP/x.h5"
"$MAKE_MAP" "$TMP/vocab.h5" "${OTHER[@]}" --vocabulary-seed 99 --id-prefix vocab-
expect_fail 1 "bow/color.*vocabulary fingerprint" \
  "$MAPMERGE" "$TMP/full.h5" "$TMP/vocab.h5" -o "$TMP/x.h5"
"$MAKE_MAP" "$TMP/noldb.h5" "${OTHER[@]}" --channels gist/color,bow/color --id-prefix noldb-
expect_fail 1 "noldb.h5 has no channel 'ldb/color'.*--common-channels" \
  "$MAPMERGE" "$TMP/full.h5" "$TMP/noldb.h5" -o "$TMP/x.h5"
[[ ! -e "$TMP/x.h5" ]] || fail "a failed merge left an output"
# --common-channels keeps what all share and agree on.
"$MAPMERGE" "$TMP/full.h5" "$TMP/noldb.h5" "$TMP/scales4.h5" -o "$TMP/common.h5" \
  --common-channels >"$TMP/out"
grep -Eq "channels: +bow/color$" "$TMP/out" || { cat "$TMP/out"; fail "--common-channels"; }
grep -Eq "dropped: +gist/color \(.*params.scales" "$TMP/out" || fail "dropped reason"
grep -Eq "dropped: +ldb/color \(missing in .*noldb.h5" "$TMP/out" || fail "dropped reason"
"$MAPINFO" --validate "$TMP/common.h5" >/dev/null || fail "common-channels output invalid"

# Frame id clashes: refused naming both maps; --prefix-ids resolves them.
cp "$TMP/full.h5" "$TMP/copy.h5"
expect_fail 1 "frame id 'frame-000000' occurs in both .*full.h5 and .*copy.h5" \
  "$MAPMERGE" "$TMP/full.h5" "$TMP/copy.h5" -o "$TMP/x.h5"
"$MAPMERGE" "$TMP/full.h5" "$TMP/copy.h5" -o "$TMP/prefixed.h5" --prefix-ids >/dev/null
"$MAPINFO" --validate "$TMP/prefixed.h5" >/dev/null || fail "prefixed output invalid"

expect_fail 1 "is the same file as input .*full.h5 \(a map cannot be merged with itself\)" \
  "$MAPMERGE" "$TMP/full.h5" "$TMP/./full.h5" -o "$TMP/x.h5"

# Output equal to an input is refused (also via another spelling), nothing is touched.
sha_full=$(sha256sum <"$TMP/full.h5")
expect_fail 1 "is an input of this run" "$MAPMERGE" "$TMP/full.h5" "$TMP/vocab.h5" -o "$TMP/./full.h5"
ln -s "$TMP/full.h5" "$TMP/link.h5"
expect_fail 1 "link.h5: is an input of this run" "$MAPMERGE" "$TMP/vocab.h5" "$TMP/full.h5" -o "$TMP/link.h5"
[[ "$(sha256sum <"$TMP/full.h5")" == "$sha_full" ]] || fail "input modified"

# Usage errors (CLI11 codes) and unreadable inputs.
expect_fail 106 "required" "$MAPMERGE" "$TMP/full.h5" "$TMP/copy.h5"
expect_fail 105 "" "$MAPMERGE" "$TMP/full.h5" "$TMP/missing.h5" -o "$TMP/x.h5"
expect_fail 114 "" "$MAPMERGE" "$TMP/full.h5" -o "$TMP/x.h5"
printf 'not a map' >"$TMP/junk.h5"
expect_fail 1 "junk.h5" "$MAPMERGE" "$TMP/full.h5" "$TMP/junk.h5" -o "$TMP/x.h5"
[[ ! -e "$TMP/x.h5" ]] || fail "a failed merge left an output"
ls "$TMP" | grep -q '\.tmp-' && fail "temporary file left behind"
echo "mapmerge tests passed"
