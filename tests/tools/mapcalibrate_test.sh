#!/usr/bin/env bash
# mapcalibrate and the stored null sample of the calibrated decision: mapbuild stores it (schema
# 1.1), --no-calibration leaves it out, mapcalibrate adds it (also to a map marked schema 1.0,
# the upgrade path), the matcher's decisions are the same whether the sample is stored or drawn
# at start-up, a schema 1.2 sample (whole walks excluded) is outdated and redrawn, trimmed maps
# carry none, and bad input fails with the file named.
#   $1 tools dir
source "$(dirname "$0")/lib.sh"
BIN="$1"
T=$TMP
"$BIN/mapcalibrate" --help >"$TMP/help.txt" && grep -q "null sample" "$TMP/help.txt" || fail "--help"
import_example "$BIN" "$T"
build() { build_example "$BIN" "$T" "$@"; }
build -o "$T/with.h5"
build -o "$T/without.h5" --no-calibration
q() { "$BIN/mapinfo" "$1" --json | $PY -c "import json,sys; c=json.load(sys.stdin)['calibration']; print(c['pseudo_queries'] if c else 0)"; }
[[ $(q "$T/with.h5") -gt 100 ]] || fail "mapbuild stored no calibration"
[[ $(q "$T/without.h5") -eq 0 ]] || fail "--no-calibration stored one"
"$BIN/mapinfo" "$T/without.h5" | grep -q "calibration:    none" || fail "mapinfo text lacks 'none'"

# Decisions: stored sample == sample drawn at start-up.
for m in with without; do
  "$BIN/mapmatch" --map "$T/$m.h5" --query "$T/winter.csv" --output "$T/$m.jsonl" 2>/dev/null
done
$PY - "$T/with.jsonl" "$T/without.jsonl" <<'PY'
import json, sys
a = [json.loads(l) for l in open(sys.argv[1])]
b = [json.loads(l) for l in open(sys.argv[2])]
assert len(a) == len(b) == 240, (len(a), len(b))
for x, y in zip(a, b):
    for k in ("status", "best_frame", "frame_index", "score", "confidence"):
        assert x[k] == y[k], (x["query_index"], k, x[k], y[k])
assert any(x["confidence"] is not None for x in a)
PY

# The upgrade path: a map marked schema 1.0 without the group gets it, in place, and is written
# at the current version (1.6).
cp "$T/without.h5" "$T/old.h5"
$PY - "$T/old.h5" <<'PY'
import h5py, sys, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    f.attrs["schema_version_minor"] = np.int32(0)
PY
"$BIN/mapcalibrate" "$T/old.h5" --json >"$T/cal.json"
$PY -c "import json; d=json.load(open('$T/cal.json')); assert d['schema_before']=='1.0' and d['pseudo_queries']>100, d"
[[ $(q "$T/old.h5") -eq $(q "$T/with.h5") ]] || fail "mapcalibrate sample size differs from mapbuild's"
"$BIN/mapinfo" "$T/old.h5" --validate >/dev/null || fail "calibrated map does not validate"
# The rewrite is in the provenance: the tool, its sample options, the map it read and its hash.
"$BIN/mapinfo" "$T/old.h5" --json | $PY -c "
import json, sys
p = json.load(sys.stdin)['provenance']
assert len(p) == 2 and p[0]['tool'] == 'mapbuild', p
last = p[-1]
assert last['tool'] == 'mapcalibrate' and last['config']['walk_length'] == 40, last
assert last['inputs'][0]['role'] == 'map' and len(last['inputs'][0]['sha256']) == 64, last" \
  || fail "mapcalibrate left no provenance entry"
"$BIN/mapinfo" "$T/old.h5" --json | $PY -c "import json,sys; v=json.load(sys.stdin)['schema_version']; assert (v['major'], v['minor']) == (1, 6), v" \
  || fail "not written at the current version 1.6"

# A sample of schema 1.2 (whole walks excluded, no `exclusion` attribute) is outdated: mapinfo
# says so, the matcher draws its own (decisions equal the map without a sample), and
# mapcalibrate redraws a current one (decisions unchanged, mapinfo no longer complains).
cp "$T/with.h5" "$T/walk.h5"
$PY - "$T/walk.h5" <<'PY'
import h5py, sys, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    f.attrs["schema_version_minor"] = np.int32(2)
    del f["calibration"].attrs["exclusion"]
    del f["calibration"].attrs["same_place_radius_m"]
    f["calibration"]["frame"][0] = 5  # A different sample: using it would change decisions.
PY
"$BIN/mapinfo" "$T/walk.h5" | grep -q "outdated sampling" || fail "mapinfo does not call a 1.2 sample outdated"
"$BIN/mapinfo" "$T/walk.h5" --json | $PY -c "import json,sys; assert json.load(sys.stdin)['calibration']['exclusion'] == 'walk'" \
  || fail "mapinfo --json exclusion of a 1.2 sample"
"$BIN/mapmatch" --map "$T/walk.h5" --query "$T/winter.csv" --output "$T/walk.jsonl" 2>/dev/null
$PY - "$T/walk.jsonl" "$T/without.jsonl" <<'PY'
import json, sys
a = [json.loads(l) for l in open(sys.argv[1])]
b = [json.loads(l) for l in open(sys.argv[2])]
for x, y in zip(a, b):
    for k in ("status", "best_frame", "frame_index", "consensus", "confidence"):
        assert x[k] == y[k], (x["query_index"], k, x[k], y[k])
PY
"$BIN/mapcalibrate" "$T/walk.h5" >/dev/null
"$BIN/mapinfo" "$T/walk.h5" | grep -q "outdated" && fail "mapcalibrate left an outdated sample"
"$BIN/mapinfo" "$T/walk.h5" --json | $PY -c "import json,sys; c=json.load(sys.stdin)['calibration']; assert c['exclusion'] == 'frame' and c['same_place_radius_m'] == 20 and c['current'], c" \
  || fail "mapcalibrate did not store a current sample"

# A schema 1.3 sample (drawn by frames alone) is current on a map of one positioned segment
# (the same-place rule excludes nothing there), but not on a map of two surveys of one route:
# mapinfo says so, the matcher draws its own (decisions equal the map without a sample) and
# mapcalibrate stores a current one. The second survey is as alike as can be (the summer
# images again, fixes with seeded noise; derived), the queries a derived night of them.
frame_sample() {
  $PY - "$1" <<'PY'
import h5py, sys, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    f.attrs["schema_version_minor"] = np.int32(3)
    del f["calibration"].attrs["same_place_radius_m"]
PY
}
cp "$T/with.h5" "$T/frame1.h5"
frame_sample "$T/frame1.h5"
"$BIN/mapinfo" "$T/frame1.h5" --json | $PY -c "import json,sys; c=json.load(sys.stdin)['calibration']; assert c['exclusion'] == 'frame' and c['same_place_radius_m'] is None and c['current'], c" \
  || fail "a 1.3 sample on a one-survey map is not current"
EX="$(cd "$(dirname "$0")/../../examples/nordland" && pwd)"
"$BIN/mapimport" --images "$EX/summer.txt" --gnss "$EX/gps_summer.csv" --gnss-noise-m 5 \
  --noise-seed 8 --name summer_again -o "$T/summer2.csv" 2>/dev/null || fail "second survey"
"$BIN/mapimport" --images "$EX/summer.txt" --derive-night --derived-images-dir "$T/night" \
  --night-seed 3 --night-exposure 0.3 -o "$T/night.csv" 2>/dev/null || fail "night queries"
build --traversal "$T/summer2.csv" -o "$T/two.h5" || fail "two-survey build"
build --traversal "$T/summer2.csv" -o "$T/two_none.h5" --no-calibration || fail "two-survey build"
"$BIN/mapinfo" "$T/two.h5" --json | $PY -c "import json,sys; c=json.load(sys.stdin)['calibration']; assert c['exclusion'] == 'frame' and c['same_place_radius_m'] == 20 and c['current'], c" \
  || fail "mapbuild did not store a same-place sample"
cp "$T/two.h5" "$T/two_frame.h5"
frame_sample "$T/two_frame.h5"
"$BIN/mapinfo" "$T/two.h5" | grep -q "same-place radius 20 m" || fail "mapinfo: same-place radius"
"$BIN/mapinfo" "$T/two_frame.h5" | grep -q "without the same-place rule" \
  || fail "mapinfo does not call a 1.3 sample on a two-survey map outdated"
"$BIN/mapcalibrate" "$T/two.h5" -o "$T/two_zero.h5" --same-place-radius-m 0 >/dev/null
for m in two two_frame two_none two_zero; do
  "$BIN/mapmatch" --map "$T/$m.h5" --query "$T/night.csv" --output "$T/$m.jsonl" 2>/dev/null \
    || fail "mapmatch $m"
done
$PY - "$T/two_frame.jsonl" "$T/two_none.jsonl" "$T/two.jsonl" <<'PY'
import json, sys
a, b, c = ([json.loads(l) for l in open(p)] for p in sys.argv[1:4])
for x, y, z in zip(a, b, c):
    for k in ("status", "best_frame", "frame_index", "consensus", "confidence"):
        assert x[k] == y[k], (x["query_index"], k, x[k], y[k])
        assert x[k] == z[k], (x["query_index"], k, x[k], z[k])
PY
[[ $? -eq 0 ]] || fail "a 1.3 sample on a two-survey map was used"
# By frames alone (radius 0) each place's copy in the other survey is its rival: nothing is
# reported; with the rule most of the night walk is.
$PY - "$T/two.jsonl" "$T/two_zero.jsonl" <<'PY' || fail "the same-place rule changed nothing"
import json, sys
a, b = ([json.loads(l) for l in open(p)] for p in sys.argv[1:3])
with_rule = sum(x["status"] == "matched" for x in a)
without = sum(x["status"] == "matched" for x in b)
assert len(a) == 240 and with_rule > 120 and without == 0, (with_rule, without)
PY
# mapmatch --null-summary prints the null the matcher ranks against: a full-window ungated
# query's own window passes the threshold (window_confidence) iff its consensus beats the bar
# of the last window length (and the query itself sees the place, is not stationary and goes
# the map's way: steps 9-11 of docs/decision.md), unless the walker was lost a few queries
# before (since_lost > 0: the queries since must place them too, step 15, so it may pass only
# if it beats the bar); it is reported iff its window passes, or it continues a track whose
# confidence passes (step 12).
"$BIN/mapmatch" --map "$T/two.h5" --null-summary --json >"$T/null.json" || fail "--null-summary"
"$BIN/mapmatch" --map "$T/two.h5" --null-summary | grep -q "bar" || fail "--null-summary text"
$PY - "$T/null.json" "$T/two.jsonl" <<'PY' || fail "--null-summary disagrees with the decisions"
import json, sys
s = json.load(open(sys.argv[1]))
rows = s["ungated"]
assert len(rows) == s["n_q"] == 10 and s["confidence_threshold"] == 0.97, s
for r in rows:
    assert 0 <= r["median"] <= r["q90"] <= r["q97"] <= r["max"] <= 1, r
    assert r["bar"] is None or r["q97"] <= r["bar"] <= r["max"], r
bar = rows[-1]["bar"]
assert bar is not None, rows[-1]  # This map's null can certify a place.
q = [json.loads(l) for l in open(sys.argv[2])]
# Full windows: n_q queries have entered (a stationary query does not enter).
entered, full = 0, []
for x in q:
    entered += not x["stationary"]
    if entered >= 10 and not x["gated"] and x["best_frame"] >= 0:
        full.append(x)
assert len(full) > 200, len(full)
for x in full:
    beats = (x["consensus"] > bar and x["current_support"] and not x["stationary"] and
             not x["against_direction"])
    passes = x["window_confidence"] > 0.97
    if x["since_lost"]:
        assert beats or not passes, (x["query_index"], x["consensus"], bar)
    else:
        assert passes == beats, (x["query_index"], x["consensus"], bar)
    carried = x["continues_track"] and x["confidence"] > 0.97
    assert (x["status"] == "matched") == (passes or carried), x["query_index"]
    if not x["continues_track"]:
        assert x["confidence"] == x["window_confidence"], x["query_index"]
assert sum(x["consensus"] > bar for x in full) > 100, "vacuous"
assert all(x["confidence"] == 0 for x in full if not x["current_support"])
PY
expect_fail 1 "no null sample" "$BIN/mapmatch" --map "$T/two.h5" --null-summary --decision paper
# It matches nothing: a walk or a live source beside it would be ignored, so it is refused.
expect_fail 108 "excludes" "$BIN/mapmatch" --map "$T/two.h5" --null-summary --video "$T/x.avi"
expect_fail 108 "excludes" "$BIN/mapmatch" --map "$T/two.h5" --null-summary --query "$T/two.h5"
"$BIN/mapcalibrate" "$T/two_frame.h5" >/dev/null
"$BIN/mapinfo" "$T/two_frame.h5" --json | $PY -c "import json,sys; c=json.load(sys.stdin)['calibration']; assert c['exclusion'] == 'frame' and c['same_place_radius_m'] == 20 and c['current'], c" \
  || fail "mapcalibrate did not redraw the two-survey sample"
expect_fail 1 "same_place_radius_m" "$BIN/mapcalibrate" "$T/two.h5" --same-place-radius-m -1
# A damaged radius in a file is an error naming the file and the attribute.
cp "$T/two.h5" "$T/bad_radius.h5"
$PY -c "
import h5py, sys
with h5py.File(sys.argv[1], 'r+') as f: f['calibration'].attrs['same_place_radius_m'] = -3.0
" "$T/bad_radius.h5"
expect_fail 1 "bad_radius.h5: /calibration/same_place_radius_m" "$BIN/mapinfo" "$T/bad_radius.h5"
expect_fail 1 "bad_radius.h5: /calibration/same_place_radius_m" "$BIN/mapmatch" --map "$T/bad_radius.h5" --null-summary

# Trimmed maps carry no sample (frame indices change); mapcalibrate -o adds it to a copy.
"$BIN/maptrim" "$T/with.h5" -o "$T/trim.h5" --frames 0:120 >/dev/null
[[ $(q "$T/trim.h5") -eq 0 ]] || fail "a trimmed map kept the null sample"
"$BIN/mapcalibrate" "$T/trim.h5" -o "$T/trim_cal.h5" >/dev/null
[[ $(q "$T/trim_cal.h5") -gt 0 ]] || fail "mapcalibrate -o wrote no sample"
[[ $(q "$T/trim.h5") -eq 0 ]] || fail "mapcalibrate -o changed its input"

# Bad input.
expect_fail 1 "nothere.h5" "$BIN/mapcalibrate" "$T/nothere.h5"
echo "not a map" >"$T/bad.h5"
expect_fail 1 "bad.h5" "$BIN/mapcalibrate" "$T/bad.h5"
expect_fail 1 "walk_length" "$BIN/mapcalibrate" "$T/with.h5" --walk-length 0
[[ ! -e "$T/nothere.h5" ]] || fail "a failed run left a file"
echo "mapcalibrate tests passed"
