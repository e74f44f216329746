#!/usr/bin/env bash
# ctest cases for maptrim: help, trims by frames / time / segment / bbox / polygon / spacing /
# channels, merge(trim(A, first half), trim(A, second half)) == A, sizes saved, failures.
# $1 = tools directory, $2 = the test-only make_ops_test_map program.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAKE_MAP="$2"
MAPTRIM="$TOOLS/maptrim"
MAPMERGE="$TOOLS/mapmerge"
MAPINFO="$TOOLS/mapinfo"
GPS="$DATA/nordland_64x32/gps_summer.csv"

# info MAP EXPR: evaluates a Python expression over `j`, mapinfo --json of MAP.
info() {
  "$MAPINFO" --json "$1" | "$PY" -c "import json,sys; j=json.load(sys.stdin); print($2)"
}
# ids MAP: the ids of the frames with a fix, in order (from mapinfo --geojson).
ids() {
  "$MAPINFO" --json "$1" --geojson "$TMP/ids.geojson" >/dev/null 2>&1
  "$PY" -c '
import json, sys
g = json.load(open(sys.argv[1]))
print("\n".join(f["properties"]["id"] for f in g["features"] if f["properties"]["type"] == "frame"))
' "$TMP/ids.geojson"
}

help_lists "$MAPTRIM" -- --output --frames --time --segment --bbox --polygon --min-spacing-m \
  --keep-channels --drop-channels --split-min-gap-frames --json

need_dataset "$GPS"

# A: 150 frames over 600 real fixes, two segments, every 13th frame without a fix.
"$MAKE_MAP" "$TMP/a.h5" --gps "$GPS" --frames 150 --segments 60 --segments 90 --track-stride 4
sha_a=$(sha256sum <"$TMP/a.h5")

# Halves, merged back: same content as A (every dataset outside /provenance).
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/h1.h5" --frames :75 >"$TMP/out"
grep -Eq "frames: +150 -> 75" "$TMP/out" || { cat "$TMP/out"; fail "summary frames"; }
grep -Eq "file size: .* -> .* \(saved " "$TMP/out" || { cat "$TMP/out"; fail "summary size"; }
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/h2.h5" --frames 75: >/dev/null
for f in h1 h2; do "$MAPINFO" --validate "$TMP/$f.h5" >/dev/null || fail "$f invalid"; done
"$MAPMERGE" "$TMP/h1.h5" "$TMP/h2.h5" -o "$TMP/back.h5" >"$TMP/out"
grep -Eq "150 in 2 segments \(1 joined" "$TMP/out" || { cat "$TMP/out"; fail "halves not joined"; }
same_content "$TMP/back.h5" "$TMP/a.h5" >/dev/null ||
  fail "merge of the halves differs from A"

# Time range: frame i has timestamp 1.7e9 + 10 i; [A, B) keeps frames 20..39.
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/t.h5" --time 1700000200:1700000400 >/dev/null
[[ "$(info "$TMP/t.h5" 'j["frames"]')" == 20 ]] || fail "--time"
# Segment.
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/s.h5" --segment 1 >/dev/null
[[ "$(info "$TMP/s.h5" 'j["frames"]')" == 90 ]] || fail "--segment"
[[ "$(info "$TMP/s.h5" 'j["segments"][0]["name"]')" == route-1 ]] || fail "--segment name"

# Bounding box, against a brute-force selection over the route's fixes.
"$MAPINFO" --json "$TMP/a.h5" --geojson "$TMP/a.geojson" >/dev/null 2>&1
BOX="63.6,10.5,64.0,11.8"
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/box.h5" --bbox "$BOX" >/dev/null
"$PY" - "$TMP/a.geojson" "$BOX" >"$TMP/expected_box" <<'EOF'
import json, sys
lat0, lon0, lat1, lon1 = map(float, sys.argv[2].split(","))
g = json.load(open(sys.argv[1]))
for f in g["features"]:
    if f["properties"]["type"] != "frame":
        continue
    lon, lat = f["geometry"]["coordinates"][:2]
    if min(lat0, lat1) <= lat <= max(lat0, lat1) and min(lon0, lon1) <= lon <= max(lon0, lon1):
        print(f["properties"]["id"])
EOF
[[ -s "$TMP/expected_box" ]] || fail "the test box should contain frames"
diff <(ids "$TMP/box.h5") "$TMP/expected_box" || fail "--bbox differs from brute force"

# Polygon with a hole (GeoJSON Feature), against brute force (even-odd ray casting in Python).
cat >"$TMP/fence.geojson" <<'EOF'
{"type": "Feature", "properties": {"name": "test"},
 "geometry": {"type": "Polygon", "coordinates": [
   [[10.3, 63.3], [12.5, 63.3], [12.5, 64.3], [10.3, 64.3], [10.3, 63.3]],
   [[11.0, 63.6], [11.6, 63.6], [11.6, 63.9], [11.0, 63.9], [11.0, 63.6]]]}}
EOF
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/poly.h5" --polygon "$TMP/fence.geojson" >"$TMP/out"
"$PY" - "$TMP/a.geojson" "$TMP/fence.geojson" >"$TMP/expected_poly" <<'EOF'
import json, sys
def inside(ring, x, y):
    c = False
    for i in range(len(ring) - 1):
        (x1, y1), (x2, y2) = ring[i][:2], ring[i + 1][:2]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            c = not c
    return c
rings = json.load(open(sys.argv[2]))["geometry"]["coordinates"]
for f in json.load(open(sys.argv[1]))["features"]:
    if f["properties"]["type"] != "frame":
        continue
    lon, lat = f["geometry"]["coordinates"][:2]
    if inside(rings[0], lon, lat) and not inside(rings[1], lon, lat):
        print(f["properties"]["id"])
EOF
[[ -s "$TMP/expected_poly" ]] || fail "the test polygon should contain frames"
diff <(ids "$TMP/poly.h5") "$TMP/expected_poly" || fail "--polygon differs from brute force"
# The hole and the missing fixes split segments (pieces keep their segment's name); with
# --split-min-gap-frames 0 each input segment stays one piece.
[[ "$(info "$TMP/poly.h5" 'len(j["segments"]) > len({s["name"] for s in j["segments"]})')" == True ]] ||
  fail "--polygon did not split"
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/poly0.h5" --polygon "$TMP/fence.geojson" \
  --split-min-gap-frames 0 >/dev/null
[[ "$(info "$TMP/poly0.h5" 'len(j["segments"]) == len({s["name"] for s in j["segments"]})')" == True ]] ||
  fail "--split-min-gap-frames 0"

# Spacing: consecutive kept frames with a fix are >= X m apart (UTM), within each segment.
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/sp.h5" --min-spacing-m 2500 >"$TMP/out"
grep -Eq "removed by filters, [1-9][0-9]* by spacing" "$TMP/out" || { cat "$TMP/out"; fail "spacing"; }
[[ "$(info "$TMP/sp.h5" 'len(j["segments"])')" == 2 ]] || fail "spacing must not split"

# Channels: dropping BoW drops the vocabulary and saves bytes; mapinfo shows it.
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/nobow.h5" --drop-channels bow/color >"$TMP/out"
grep -q "vocabulary dropped" "$TMP/out" || fail "vocabulary not reported dropped"
[[ "$(info "$TMP/nobow.h5" 'j["vocabulary"] is None')" == True ]] || fail "vocabulary kept"
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/ldb.h5" --keep-channels ldb/color --json >"$TMP/json"
"$PY" -c '
import json, sys
j = json.load(open(sys.argv[1]))
assert j["channels"] == ["ldb/color"], j
assert j["output_file_bytes"] < j["input_file_bytes"] / 3, j
' "$TMP/json" || fail "--keep-channels summary"
[[ "$(info "$TMP/ldb.h5" '[c["name"] for c in j["channels"]]')" == "['ldb/color']" ]] ||
  fail "--keep-channels content"
# Combined filters intersect; every output validates.
"$MAPTRIM" "$TMP/a.h5" -o "$TMP/combo.h5" --frames 10:140 --segment 1 --min-spacing-m 1000 \
  --drop-channels gist/color >/dev/null
for f in t s box poly poly0 sp nobow ldb combo; do
  "$MAPINFO" --validate "$TMP/$f.h5" >/dev/null || fail "$f.h5 does not validate"
done

# Failures.
expect_fail 105 "frame range '1-5'" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --frames 1-5
expect_fail 105 "frame range '9:3'" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --frames 9:3
expect_fail 105 "time range" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --time abc
expect_fail 105 "bounding box" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --bbox 1,2,3
expect_fail 108 "excludes" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --keep-channels a/b \
  --drop-channels c/d
expect_fail 106 "required" "$MAPTRIM" "$TMP/a.h5"
expect_fail 1 "beyond the map's 150 frames" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --frames 0:151
expect_fail 1 "segment 2: the map has 2 segments" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --segment 2
expect_fail 1 "no channel 'nope/color' \(channels: gist/color, ldb/color, bow/color\)" \
  "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --keep-channels nope/color
expect_fail 1 "no channel left" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" \
  --drop-channels gist/color,ldb/color,bow/color
expect_fail 1 "no frame passes the filters .*the bounding box keeps 0" \
  "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --bbox 0,0,1,1
expect_fail 1 "--polygon: .*missing.geojson" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" \
  --polygon "$TMP/missing.geojson"
printf '{"type":"Polygon","coordinates":[[[10,63],[12,63],[12,64],[10,64]]]}' >"$TMP/open.geojson"
expect_fail 1 "open.geojson: coordinates\[0\]: linear ring is not closed" \
  "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" --polygon "$TMP/open.geojson"
printf '{"type":"Polygon",' >"$TMP/broken.geojson"
expect_fail 1 "broken.geojson: not valid JSON" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/x.h5" \
  --polygon "$TMP/broken.geojson"
expect_fail 1 "is an input of this run" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/a.h5" --frames 0:10
expect_fail 1 "is an input of this run" "$MAPTRIM" "$TMP/a.h5" -o "$TMP/../$(basename "$TMP")/a.h5"
expect_fail 105 "" "$MAPTRIM" "$TMP/none.h5" -o "$TMP/x.h5"
[[ ! -e "$TMP/x.h5" ]] || fail "a failed trim left an output"
ls "$TMP" | grep -q '\.tmp-' && fail "temporary file left behind"
[[ "$(sha256sum <"$TMP/a.h5")" == "$sha_a" ]] || fail "the input map was modified"
echo "maptrim tests passed"
