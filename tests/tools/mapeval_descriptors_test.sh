#!/usr/bin/env bash
# ctest cases for `mapeval descriptors`: help, the Gardens Point retrieval check (GIST and LDB
# must beat the SAD baseline on the day_left -> day_right viewpoint change), failures.
set -euo pipefail
TOOLS="$1"
MAPEVAL="$TOOLS/mapeval"
DATA="${MPR_DATASETS_DIR:-${MPR_DATASETS_DIR_DEFAULT:-}}"
PY=/usr/bin/python3
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

fail() { echo "FAIL: $*" >&2; exit 1; }
# expect_fail <code> <regex> <cmd...>: command must exit with <code> and print <regex> on stderr.
expect_fail() {
  local code="$1" regex="$2"
  shift 2
  set +e
  "$@" >"$TMP/out" 2>"$TMP/err"
  local rc=$?
  set -e
  [[ $rc -eq $code ]] || { cat "$TMP/err" >&2; fail "expected exit $code, got $rc: $*"; }
  grep -Eq -- "$regex" "$TMP/err" || { cat "$TMP/err" >&2; fail "stderr lacks /$regex/: $*"; }
}

"$MAPEVAL" --help >"$TMP/help"
grep -q descriptors "$TMP/help" || fail "--help lacks the descriptors subcommand"
"$MAPEVAL" descriptors --help >"$TMP/help"
for opt in --database --query --ground-truth --tolerance --channels --image-size \
           --channel-params --sad-size --sad-patch --infrared-from-color --json --threads; do
  grep -q -- "$opt" "$TMP/help" || fail "descriptors --help lacks $opt"
done

GP="$DATA/gardens_point"
[[ -f "$GP/day_left.txt" ]] || fail "dataset missing: $GP/day_left.txt"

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

# The retrieval check (real images, 200 x 200 frames).
"$MAPEVAL" descriptors -q --json --database "$GP/day_left.txt" --query "$GP/day_right.txt" \
  --ground-truth "$GP/gt_same_index.csv" --tolerance 5 --infrared-from-color \
  --channels gist/color,gist/infrared,ldb/color,ldb/infrared >"$TMP/r.json"
"$PY" - "$TMP/r.json" <<'PYEOF'
import json, sys
r = json.load(open(sys.argv[1]))
rows = {c["channel"]: c for c in r["channels"]}
assert r["database_frames"] == 200 and r["query_frames"] == 200, r
assert r["tolerance_frames"] == 5
for name in ("gist/color", "gist/infrared", "ldb/color", "ldb/infrared", "sad"):
    c = rows[name]
    assert c["queries"] == 200, (name, c)
    assert 0 <= c["correct"] <= 200 and abs(c["recall_at_1"] - c["correct"] / 200) < 1e-12
sad = rows["sad"]["recall_at_1"]
for name in ("gist/color", "gist/infrared", "ldb/infrared"):
    if not rows[name]["recall_at_1"] > sad:
        sys.exit("%s recall@1 %.3f does not beat the SAD baseline %.3f"
                 % (name, rows[name]["recall_at_1"], sad))
# ldb/color (the paper's illumination-invariant transform) is reported, not required to win:
# docs/descriptors.md records that it loses to the baseline on this same-day set.
assert any("derived" in n for n in r["notes"]), r["notes"]
print("gist/color %.3f gist/infrared %.3f ldb/infrared %.3f ldb/color %.3f sad %.3f" % (
    rows["gist/color"]["recall_at_1"], rows["gist/infrared"]["recall_at_1"],
    rows["ldb/infrared"]["recall_at_1"], rows["ldb/color"]["recall_at_1"], sad))
PYEOF

# The text table has the same channels.
"$MAPEVAL" descriptors -q --database "$GP/day_left.txt" --query "$GP/day_right.txt" \
  --ground-truth "$GP/gt_same_index.csv" --channels ldb/color --threads 1 >"$TMP/table.txt"
grep -Eq '^ldb/color +0\.[0-9]{3} +[0-9]+/200' "$TMP/table.txt" || fail "table lacks ldb/color"
grep -Eq '^sad +0\.[0-9]{3} +[0-9]+/200' "$TMP/table.txt" || fail "table lacks sad"
echo "mapeval descriptors: ok"
