#!/usr/bin/env bash
# ctest cases for mapinfo: help, usage errors, summary, --json, --validate (good, broken,
# corrupt), --geojson parsed back. $1 = tools dir, $2 = make_test_map (synthetic maps).
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAKE_MAP="$2"
MAPINFO="$TOOLS/mapinfo"

have_h5py() { [[ -x $PY ]] && $PY -c 'import h5py' 2>/dev/null; }

# --help
"$MAPINFO" --help >"$TMP/help"
for opt in MAP --json --validate --geojson; do
  grep -q -- "$opt" "$TMP/help" || fail "--help lacks $opt"
done

# Usage errors: CLI11's codes (>= 100).
set +e
"$MAPINFO" >/dev/null 2>&1; rc=$?
"$MAPINFO" a.h5 --bogus >/dev/null 2>&1; rc2=$?
set -e
[[ $rc -ge 100 && $rc2 -ge 100 ]] || fail "usage errors should exit >= 100 (got $rc, $rc2)"

# Missing and non-map files.
expect_fail 1 "error: .*nope.h5: no such file" "$MAPINFO" "$TMP/nope.h5"
echo "not a map" >"$TMP/text.h5"
expect_fail 1 "error: .*text.h5: not an HDF5 file" "$MAPINFO" "$TMP/text.h5"

# A synthetic map: 3 segments, all channel kinds, some frames without a fix.
"$MAKE_MAP" "$TMP/m.h5" --seed 7 --segments 3
"$MAPINFO" "$TMP/m.h5" >"$TMP/summary"
for pat in "^frames: +[0-9]+ \([0-9]+ with a GNSS fix\)" "^route length: +[0-9.]+ m" \
           "^bounding box: +lat" "^UTM zone: +32N" "^segments: +3" "gist/color: l2, float32" \
           "ldb/infrared: hamming, uint8 x 32" "bow/color: bow_l1" "fingerprint [0-9a-f]{64}" \
           "^matcher: +n_q=" "^provenance: +2 entries" "^file size: "; do
  grep -Eq -- "$pat" "$TMP/summary" || { cat "$TMP/summary" >&2; fail "summary lacks /$pat/"; }
done

# --json: one object, parsed by python.
"$MAPINFO" "$TMP/m.h5" --json >"$TMP/summary.json"
$PY - "$TMP/summary.json" <<'PYEOF' || fail "--json output check failed"
import json, sys, re
j = json.load(open(sys.argv[1]))
assert j["frames"] > 0 and 0 < j["frames_with_fix"] <= j["frames"], j
assert j["route_length_m"] > 0
assert j["utm"] == {"zone": 32, "north": True}
assert len(j["segments"]) == 3 and sum(s["frame_count"] for s in j["segments"]) == j["frames"]
assert [c["name"] for c in j["channels"]] == ["gist/color", "ldb/infrared", "bow/color"]
assert all(c["rows"] == j["frames"] and c["bytes"] > 0 for c in j["channels"])
assert re.fullmatch("[0-9a-f]{64}", j["vocabulary"]["fingerprint"])
assert -90 <= j["bbox"]["min_lat_deg"] <= j["bbox"]["max_lat_deg"] <= 90
assert j["file_size_bytes"] > 0 and j["schema_version"]["major"] == 1
assert set(j["matcher"]["weights"]) == {"gist/color", "ldb/infrared", "bow/color"}
assert len(j["provenance"]) == 2
PYEOF

# --validate on a good map.
"$MAPINFO" "$TMP/m.h5" --validate >"$TMP/valid"
grep -q "^validation: *ok" "$TMP/valid" || fail "--validate did not report ok"

# --geojson, parsed back.
"$MAPINFO" "$TMP/m.h5" --geojson "$TMP/route.geojson" >/dev/null
[[ -s "$TMP/route.geojson" ]] || fail "--geojson wrote nothing"
ls "$TMP" | grep -q "tmp-" && fail "temporary file left behind"
$PY - "$TMP/route.geojson" "$TMP/summary.json" <<'PYEOF' || fail "GeoJSON check failed"
import json, sys
g = json.load(open(sys.argv[1]))
s = json.load(open(sys.argv[2]))
assert g["type"] == "FeatureCollection"
lines = [f for f in g["features"] if f["geometry"]["type"] == "LineString"]
points = [f for f in g["features"] if f["geometry"]["type"] == "Point"]
assert len(points) == s["frames_with_fix"]
per_segment = [sum(1 for p in points if p["properties"]["segment"] == k) for k in range(3)]
# One LineString per segment with at least two fixes (RFC 7946 needs two positions).
assert len(lines) == sum(1 for n in per_segment if n >= 2), (len(lines), per_segment)
ids = [p["properties"]["id"] for p in points]
assert len(set(ids)) == len(ids) and all(ids)
for p in points:
    lon, lat = p["geometry"]["coordinates"]
    assert s["bbox"]["min_lat_deg"] <= lat <= s["bbox"]["max_lat_deg"]
    assert s["bbox"]["min_lon_deg"] <= lon <= s["bbox"]["max_lon_deg"]
    assert 0 <= p["properties"]["segment"] < 3
    for key in ("alt_m", "accuracy_m", "timestamp_s"):  # numbers (or null), never strings
        v = p["properties"][key]
        assert v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)), (key, v)
assert any(isinstance(p["properties"]["alt_m"], float) for p in points), "no altitude exported"
assert sum(l["properties"]["frames_with_fix"] for l in lines) == sum(n for n in per_segment if n >= 2)
PYEOF

# A map without any fix: no bbox, empty GeoJSON.
"$MAKE_MAP" "$TMP/nofix.h5" --seed 3 --no-fixes
"$MAPINFO" "$TMP/nofix.h5" --validate --geojson "$TMP/nofix.geojson" >"$TMP/nofix.txt"
grep -q "none (no GNSS fixes)" "$TMP/nofix.txt" || fail "no-fix summary"
$PY -c 'import json,sys; g=json.load(open(sys.argv[1])); assert g["features"] == []' \
  "$TMP/nofix.geojson" || fail "no-fix GeoJSON should have no features"

# A broken map (UTM of one frame moved 5 m): --validate exits 1 naming the frame.
if have_h5py; then
  cp "$TMP/m.h5" "$TMP/broken.h5"
  idx=$($PY - "$TMP/broken.h5" <<'PYEOF'
import h5py, sys
with h5py.File(sys.argv[1], "r+") as f:
    valid = f["frames/gnss_valid"][:]
    i = int(next(k for k in range(len(valid)) if valid[k] == 1 and k > 0))
    e = f["frames/easting_m"]
    e[i] = e[i] + 5.0
print(i)
PYEOF
)
  "$MAPINFO" "$TMP/broken.h5" >/dev/null || fail "a map with a moved frame still reads"
  expect_fail 1 "error: .*broken.h5: frames\[$idx\] .*from the projection" \
    "$MAPINFO" "$TMP/broken.h5" --validate --geojson "$TMP/broken.geojson"
  [[ -e "$TMP/broken.geojson" ]] && fail "GeoJSON written for a map that failed validation"
  # --json --validate: still one JSON object on stdout, with the verdict.
  set +e
  "$MAPINFO" "$TMP/broken.h5" --validate --json >"$TMP/broken.json" 2>/dev/null; rc=$?
  set -e
  [[ $rc -eq 1 ]] || fail "--json --validate on a broken map should exit 1"
  $PY -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["valid"] is False and "frames[" in j["validation_error"]' \
    "$TMP/broken.json" || fail "--json verdict"
else
  [[ "${CI:-}" == "true" ]] && fail "h5py missing in CI"
  echo "note: /usr/bin/python3 with h5py missing; broken-map case skipped" >&2
fi

# A corrupt (truncated) file: error, never a crash.
head -c 4000 "$TMP/m.h5" >"$TMP/cut.h5"
expect_fail 1 "error: .*cut.h5" "$MAPINFO" "$TMP/cut.h5" --validate

echo "mapinfo tests passed"
