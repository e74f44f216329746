#!/usr/bin/env bash
# ctest cases for maptune: help, usage and data errors, an end-to-end tuning run on a real map
# (Corridor, built with mapbuild), parameter file and report, determinism across thread counts,
# the matches cache, evaluation on the held-apart half, and --write read back from the map.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAPTUNE="$TOOLS/maptune"
MAPBUILD="$TOOLS/mapbuild"


# --help names the fixed interface and the search options.
help_lists "$MAPTUNE" -- --map --query --ground-truth --tolerance --write --params-out --report \
  --seed --threads --population --generations --elite --crossover-rate --mutation-rate \
  --restarts --combine --fitness --threshold-objective --required-precision --v-min-values \
  --n-q-range --evaluate-on --evaluate-gt --save-matches --load-matches --weight-search-n-q

# Usage errors (CLI11 codes) and option errors.
expect_fail 106 "required" "$MAPTUNE" --query q.txt --ground-truth g.csv
expect_fail 108 "excludes" "$MAPTUNE" --map m.h5 --write --params-out p.json --query q --ground-truth g

CORRIDOR="$DATA/corridor"
need_dataset "$CORRIDOR/ref.txt"

# A real map: the Corridor reference walk, GIST and LDB on color.
"$MAPBUILD" --traversal "$CORRIDOR/ref.txt" -o "$TMP/map.h5" --channels gist/color,ldb/color \
  --threads 2 -q
# Query halves: frames 0..55 train, 56..110 test (absolute paths; ground truth re-indexed).
awk -v d="$CORRIDOR" 'NR<=56 {print d "/" $0}' "$CORRIDOR/query.txt" >"$TMP/train.txt"
awk -v d="$CORRIDOR" 'NR>56 {print d "/" $0}' "$CORRIDOR/query.txt" >"$TMP/test.txt"
awk -F, '/^#/ {next} $1<56 {print}' "$CORRIDOR/gt_vprbench_pm2.csv" >"$TMP/gt_train.csv"
awk -F, 'BEGIN{OFS=","} /^#/ {next} $1>=56 {$1=$1-56; print}' "$CORRIDOR/gt_vprbench_pm2.csv" \
  >"$TMP/gt_test.csv"

expect_fail 1 "pairs" "$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt"
expect_fail 1 "missing.csv" "$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" \
  --ground-truth "$TMP/missing.csv"
expect_fail 1 "fitness.*accuracy" "$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" \
  --ground-truth "$TMP/gt_train.csv" --fitness accuracy
expect_fail 1 "v-min-values" "$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" \
  --ground-truth "$TMP/gt_train.csv" --v-min-values 0.5:0.1:0.1
expect_fail 1 "elite_count" "$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" \
  --ground-truth "$TMP/gt_train.csv" --population 10 --elite 10

SMALL=(--population 40 --generations 8 --restarts 2 --elite 2 --seed 5)
# End to end: parameter file, report, matches cache.
"$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" --ground-truth "$TMP/gt_train.csv" \
  "${SMALL[@]}" --threads 2 --params-out "$TMP/p2.json" --report "$TMP/report" \
  --save-matches "$TMP/matches.json" >"$TMP/summary.json" 2>"$TMP/err" ||
  { cat "$TMP/err" >&2; fail "tuning run failed"; }
grep -q "maptune: parameters" "$TMP/err" || fail "no parameter table on stderr"
for f in summary.json f1_vs_vmin.png f1_vs_nq.png pr_curve.png weights.png; do
  [[ -s "$TMP/report/$f" ]] || fail "report lacks $f"
done
$PY - "$TMP/summary.json" "$TMP/p2.json" <<'EOF' || fail "summary or parameter file malformed"
import json, sys
s = json.load(open(sys.argv[1])); p = json.load(open(sys.argv[2]))
assert p["format"] == "mpr-matcher-params" and p["version"] == 1, p
assert set(p["weights"]) == {"gist/color", "ldb/color"}, p["weights"]
assert 3 <= p["n_q"] <= 79 and 0.1 - 1e-9 <= p["v_min"] <= 0.75 + 1e-9, p
assert abs(p["v_max"] * p["v_min"] - 1) < 1e-9 and 0 <= p["threshold"] < 1, p
assert s["params"]["n_q"] == p["n_q"] and s["params"]["weights"] == p["weights"]
r = s["result"]
assert len(r["v_min_sweep"]) == 14 and len(r["n_q_sweep"]) == 77
assert len(r["weight_search"]["runs"]) == 2 and s["training"][0]["queries"] == 56
EOF

# The weight search through the cone (--weight-search-n-q > 1) is recorded; 0 is refused.
expect_fail 1 "weight_search_n_q" "$MAPTUNE" --map "$TMP/map.h5" \
  --load-matches "$TMP/matches.json" "${SMALL[@]}" --weight-search-n-q 0
"$MAPTUNE" --map "$TMP/map.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" \
  --weight-search-n-q 4 -q >"$TMP/nq4.json"
$PY - "$TMP/nq4.json" <<'EOF' || fail "--weight-search-n-q not applied"
import json, sys
ws = json.load(open(sys.argv[1]))["result"]["weight_search"]
assert ws["n_q"] == 4, ws.get("n_q")
EOF

# Same seed, other thread count, and from the cache: the same parameters.
"$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" --ground-truth "$TMP/gt_train.csv" \
  "${SMALL[@]}" --threads 1 --params-out "$TMP/p1.json" -q >/dev/null
"$MAPTUNE" --map "$TMP/map.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" \
  --params-out "$TMP/pc.json" -q >/dev/null
$PY - "$TMP/p1.json" "$TMP/p2.json" "$TMP/pc.json" <<'EOF' || fail "results differ"
import json, sys
ps = [json.load(open(f)) for f in sys.argv[1:]]
for p in ps: p.pop("provenance")
assert ps[0] == ps[1] == ps[2], ps
EOF

# Honest evaluation on the held-apart half: three parameter sets side by side.
"$MAPTUNE" --map "$TMP/map.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" \
  --evaluate-on "$TMP/test.txt" --evaluate-gt "$TMP/gt_test.csv" >"$TMP/eval.json" 2>"$TMP/err"
grep -q "paper defaults" "$TMP/err" || fail "no evaluation table"
$PY - "$TMP/eval.json" <<'EOF' || fail "evaluation malformed"
import json, sys
e = json.load(open(sys.argv[1]))["evaluation"]
labels = [r["label"] for r in e["results"]]
assert labels == ["paper defaults", "map stored", "tuned"], labels
assert e["walks"][0]["queries"] == 55
for r in e["results"]:
    assert 0 <= r["at_threshold"]["f1"] <= 1 and r["num_queries"] == 55
EOF
# Evaluate a parameter file without tuning.
"$MAPTUNE" --map "$TMP/map.h5" --evaluate-params "$TMP/p2.json" --evaluate-on "$TMP/test.txt" \
  --evaluate-gt "$TMP/gt_test.csv" -q >"$TMP/eval2.json"
grep -q '"params file"' "$TMP/eval2.json" || fail "no params file row"

# --write stores the parameters in the map: a run that keeps everything reads them back.
cp "$TMP/map.h5" "$TMP/map_w.h5"
"$MAPTUNE" --map "$TMP/map_w.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" --write -q \
  >"$TMP/w.json"
"$MAPTUNE" --map "$TMP/map_w.h5" --load-matches "$TMP/matches.json" --no-weight-search \
  --no-v-sweep --no-n-q-sweep --keep-threshold -q >"$TMP/r.json"
$PY - "$TMP/w.json" "$TMP/r.json" "$TMP/p2.json" <<'EOF' || fail "written map parameters differ"
import json, sys
w, r, p = [json.load(open(f)) for f in sys.argv[1:]]
assert w["outputs"]["map"].endswith("map_w.h5")
assert w["map"]["stored_params"]["n_q"] == 10  # Before writing: the paper default.
assert r["map"]["stored_params"] == w["params"], (r["map"]["stored_params"], w["params"])
assert r["params"] == w["params"]
pp = dict(p); pp.pop("provenance"); pp.pop("format"); pp.pop("version")
assert pp == w["params"], (pp, w["params"])
EOF
# A missing map is an error naming it; nothing is written.
expect_fail 1 "nomap.h5" "$MAPTUNE" --map "$TMP/nomap.h5" --load-matches "$TMP/matches.json" \
  --params-out "$TMP/never.json"
[[ ! -e "$TMP/never.json" ]] || fail "output written despite an error"
echo "maptune tests passed"
