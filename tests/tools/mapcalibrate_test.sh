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
# at the current version (1.3).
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
"$BIN/mapinfo" "$T/old.h5" --json | $PY -c "import json,sys; v=json.load(sys.stdin)['schema_version']; assert (v['major'], v['minor']) == (1, 3), v" \
  || fail "not written at the current version 1.3"

# A sample of schema 1.2 (whole walks excluded, no `exclusion` attribute) is outdated: mapinfo
# says so, the matcher draws its own (decisions equal the map without a sample), and
# mapcalibrate redraws a current one (decisions unchanged, mapinfo no longer complains).
cp "$T/with.h5" "$T/walk.h5"
$PY - "$T/walk.h5" <<'PY'
import h5py, sys, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    f.attrs["schema_version_minor"] = np.int32(2)
    del f["calibration"].attrs["exclusion"]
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
"$BIN/mapinfo" "$T/walk.h5" --json | $PY -c "import json,sys; assert json.load(sys.stdin)['calibration']['exclusion'] == 'frame'" \
  || fail "mapcalibrate did not store a current sample"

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
