#!/usr/bin/env bash
# ctest cases for `mapeval descriptors`: help, the retrieval quality bar (every GIST, LDB
# and BoW channel must beat the SAD baseline on Gardens Point day_left -> day_right and Corridor
# ref -> query, both viewpoint change), failures.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAPEVAL="$TOOLS/mapeval"


"$MAPEVAL" --help >"$TMP/help"
grep -q descriptors "$TMP/help" || fail "--help lacks the descriptors subcommand"
help_lists "$MAPEVAL" descriptors -- --database --query --ground-truth --tolerance --channels \
  --image-size --channel-params --sad-size --sad-patch --infrared-from-color --json --threads

GP="$DATA/gardens_point"
CO="$DATA/corridor"
need_dataset "$GP/day_left.txt" "$CO/ref.txt"

# Usage errors: CLI11 codes (>= 100).
set +e
"$MAPEVAL" descriptors --database "$GP/day_left.txt" >/dev/null 2>&1
rc=$?
"$MAPEVAL" >/dev/null 2>&1
rc2=$?
set -e
[[ $rc -ge 100 ]] || fail "missing --query/--ground-truth: expected a CLI11 code, got $rc"
[[ $rc2 -ge 100 ]] || fail "no subcommand: expected a CLI11 code, got $rc2"

# Data errors: exit 1, message naming the culprit.
expect_fail 1 "sift" "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" \
  --query "$GP/day_right.txt" --ground-truth "$GP/gt_same_index.csv" --channels sift/color
expect_fail 1 "bow/depth" "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" \
  --query "$GP/day_right.txt" --ground-truth "$GP/gt_same_index.csv" --channels bow/depth
expect_fail 1 "no_such_gt.csv" "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" \
  --query "$GP/day_right.txt" --ground-truth "$TMP/no_such_gt.csv" --channels ldb/color
expect_fail 1 "infrared" "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" \
  --query "$GP/day_right.txt" --ground-truth "$GP/gt_same_index.csv" --channels ldb/ir
expect_fail 1 "scales" "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" \
  --query "$GP/day_right.txt" --ground-truth "$GP/gt_same_index.csv" --channels gist/color \
  --channel-params '{"gist/color":{"scales":2}}'
expect_fail 1 "not valid JSON" "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" \
  --query "$GP/day_right.txt" --ground-truth "$GP/gt_same_index.csv" --channel-params '{'

# The quality bar: on both viewpoint-change sets every real descriptor of color and
# (derived) infrared beats the SAD baseline of the same run, single frame, tolerance 5 frames.
CHANNELS=gist/color,ldb/color,bow/color,gist/infrared,ldb/infrared,bow/infrared
"$MAPEVAL" descriptors -q --json --database "$GP/day_left.txt" --query "$GP/day_right.txt" \
  --ground-truth "$GP/gt_same_index.csv" --tolerance 5 --infrared-from-color \
  --channels "$CHANNELS" >"$TMP/gardens.json"
"$MAPEVAL" descriptors -q --json --database "$CO/ref.txt" --query "$CO/query.txt" \
  --ground-truth "$CO/gt_vprbench_pm2.csv" --tolerance 5 --infrared-from-color \
  --channels "$CHANNELS" >"$TMP/corridor.json"
"$PY" - "$TMP/gardens.json" 200 "$TMP/corridor.json" 111 <<'PYEOF'
import json, sys
channels = ("gist/color", "ldb/color", "bow/color", "gist/infrared", "ldb/infrared",
            "bow/infrared")
failures = []
for path, n in ((sys.argv[1], int(sys.argv[2])), (sys.argv[3], int(sys.argv[4]))):
    r = json.load(open(path))
    rows = {c["channel"]: c for c in r["channels"]}
    assert r["database_frames"] == n and r["query_frames"] == n, r
    assert r["tolerance_frames"] == 5
    for name in channels + ("sad",):
        c = rows[name]
        assert c["queries"] == n, (name, c)
        assert 0 <= c["correct"] <= n and abs(c["recall_at_1"] - c["correct"] / n) < 1e-12
    assert any("derived" in note for note in r["notes"]), r["notes"]
    sad = rows["sad"]["recall_at_1"]
    print("%s: %s, sad %.3f" % (path.split("/")[-1], ", ".join(
        "%s %.3f" % (name, rows[name]["recall_at_1"]) for name in channels), sad))
    failures += ["%s: %s recall@1 %.3f does not beat the SAD baseline %.3f"
                 % (path, name, rows[name]["recall_at_1"], sad)
                 for name in channels if not rows[name]["recall_at_1"] > sad]
if failures:
    sys.exit("\n".join(failures))
PYEOF

# cnn/color through the same command, with a small real ONNX network generated here (random
# weights fixed by the seed: this checks the plumbing, not CNN features; no model ships).
if "$PY" "$MPR_SOURCE_DIR/tests/match/cnn/make_tiny_cnn.py" "$TMP/tiny.onnx" 3; then
  "$MAPEVAL" descriptors -q --json --database "$GP/day_left.txt" --query "$GP/day_right.txt" \
    --ground-truth "$GP/gt_same_index.csv" --channels cnn/color \
    --channel-params "{\"cnn/color\":{\"model_path\":\"$TMP/tiny.onnx\",\"layers\":[\"relu2\"],\"input_width\":64,\"input_height\":48}}" \
    >"$TMP/cnn.json"
  "$PY" - "$TMP/cnn.json" <<'PYEOF'
import json, sys
rows = {c["channel"]: c for c in json.load(open(sys.argv[1]))["channels"]}
c = rows["cnn/color"]
assert c["queries"] == 200 and 0 <= c["correct"] <= 200, c
print("cnn/color (random tiny net) recall@1 %.3f, sad %.3f" % (c["recall_at_1"],
                                                             rows["sad"]["recall_at_1"]))
PYEOF
  # Without a model: the shipped network (libmatch/src/cnn/networks/), the single-frame goal
  # recall@1 >= 0.95 on Gardens Point left/right.
  "$MAPEVAL" descriptors -q --database "$GP/day_left.txt" --query "$GP/day_right.txt" \
    --ground-truth "$GP/gt_same_index.csv" --channels cnn/color --json >"$TMP/shipped.json"
  "$PY" - "$TMP/shipped.json" <<'PYEOF'
import json, sys
d = json.load(open(sys.argv[1]))
rows = {c["channel"]: c for c in d["channels"]}
r = rows["cnn/color"]["recall_at_1"]
print("cnn/color (shipped network) recall@1 %.3f" % r)
assert r >= 0.95, r
PYEOF
else
  [[ "${CI:-}" == true ]] && fail "python3-onnx missing in CI"
  echo "note: python3-onnx missing; cnn/color case skipped"
fi

# The text table has the same channels.
"$MAPEVAL" descriptors -q --database "$GP/day_left.txt" --query "$GP/day_right.txt" \
  --ground-truth "$GP/gt_same_index.csv" --channels ldb/color --threads 1 >"$TMP/table.txt"
grep -Eq '^ldb/color +0\.[0-9]{3} +[0-9]+/200' "$TMP/table.txt" || fail "table lacks ldb/color"
grep -Eq '^sad +0\.[0-9]{3} +[0-9]+/200' "$TMP/table.txt" || fail "table lacks sad"
echo "mapeval descriptors: ok"
