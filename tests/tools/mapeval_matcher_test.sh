#!/usr/bin/env bash
# ctest cases for `mapeval matcher`: help, dataset description files (the built-in one and an
# edited copy; bad files name the file and the key), and a short real run on Corridor.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAPEVAL="$TOOLS/mapeval"
SRC="${MPR_SOURCE_DIR:?}"

help_lists "$MAPEVAL" matcher -- --datasets --datasets-file --only --tolerance --max-frames \
  --seed --work-dir --threads --json

need_dataset "$DATA/corridor/ref.txt"

# Names outside the description file, and bad description files.
expect_fail 1 "only: unknown dataset 'kitti' \(eval_datasets.json \(built into mapeval\) has: gardens_point, corridor, nordland\)" \
  "$MAPEVAL" matcher --datasets "$DATA" --only kitti -q
$PY - "$SRC/tools/eval_datasets.json" "$TMP" <<'PYEOF'
import json, sys
d = json.load(open(sys.argv[1]))
d["datasets"][1]["query"]["imags"] = "corridor/query.txt"
json.dump(d, open(sys.argv[2] + "/typo.json", "w"))
d = json.load(open(sys.argv[1]))
d["datasets"][1]["notes"] = ["gate {gnss_radius}"]
json.dump(d, open(sys.argv[2] + "/placeholder.json", "w"))
d = json.load(open(sys.argv[1]))
d["datasets"][1]["name"] = "corridor_edited"
json.dump(d, open(sys.argv[2] + "/edited.json", "w"))
PYEOF
expect_fail 1 "typo.json: datasets\[1\].query.imags: unknown key" \
  "$MAPEVAL" matcher --datasets "$DATA" --datasets-file "$TMP/typo.json" --only corridor -q
expect_fail 1 "placeholder.json: datasets\[1\].notes\[0\]: placeholder \{gnss_radius\}" \
  "$MAPEVAL" matcher --datasets "$DATA" --datasets-file "$TMP/placeholder.json" -q
echo '{' >"$TMP/broken.json"
expect_fail 1 "broken.json: not valid JSON" \
  "$MAPEVAL" matcher --datasets "$DATA" --datasets-file "$TMP/broken.json" -q

# A short real run from the built-in descriptions and from an edited copy: same figures.
"$MAPEVAL" matcher --datasets "$DATA" --only corridor --max-frames 20 --threads 2 --json -q \
  >"$TMP/builtin.json"
"$MAPEVAL" matcher --datasets "$DATA" --datasets-file "$TMP/edited.json" \
  --only corridor_edited --max-frames 20 --threads 2 --json -q >"$TMP/edited_run.json"
$PY - "$TMP/builtin.json" "$TMP/edited_run.json" <<'PYEOF'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
assert [d["name"] for d in a["datasets"]] == ["corridor"], a["datasets"]
d = a["datasets"][0]
assert d["query_frames"] == 20 and d["tolerance"] == 5, d
assert "accepted = same index +-7" in " ".join(d["notes"]), d["notes"]
methods = {(r["method"], r["n_q"]) for r in a["rows"]}
assert {("fused", 10), ("fused", 1), ("sad", 10), ("gist/color", 10)} <= methods, methods
assert not any(r["gated"] for r in a["rows"]), "corridor has no GNSS: no gated rows"
strip = lambda rows: [{k: v for k, v in r.items() if k not in ("dataset", "matching_us_per_query")}
                      for r in rows]
assert strip(a["rows"]) == strip(b["rows"]), "an edited copy of the file gives other figures"
PYEOF
echo "mapeval matcher: ok"
