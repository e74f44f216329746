#!/usr/bin/env bash
# ctest cases for maptune: help, usage and data errors, an end-to-end tuning run on a real map
# (Corridor, built with mapbuild), parameter file and report, determinism across thread counts,
# the matches cache, evaluation on the held-apart half, and --write read back from the map;
# off-route training (a map of half the route, the whole query walk): the calibrated decision
# tuned with the false-alarm objective, its figures equal to mapmatch's for the same parameters,
# the confidence threshold stored by --write and used by mapmatch.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAPTUNE="$TOOLS/maptune"
MAPBUILD="$TOOLS/mapbuild"
# The calibrated decision's revision (kCalibratedDecisionRevision, matcher.h): what maptune
# records and mapmatch compares with.
export REV=16


# --help names the fixed interface and the search options.
help_lists "$MAPTUNE" -- --map --query --ground-truth --tolerance --write --params-out --report \
  --seed --threads --population --generations --elite --crossover-rate --mutation-rate \
  --restarts --combine --fitness --threshold-objective --required-precision --v-min-values \
  --n-q-range --evaluate-on --evaluate-gt --save-matches --load-matches --weight-search-n-q \
  --decision --objective --min-precision --max-false-alarm-rate --stationary-fraction

# Usage errors (CLI11 codes) and option errors.
expect_fail 106 "required" "$MAPTUNE" --query q.txt --ground-truth g.csv
expect_fail 108 "excludes" "$MAPTUNE" --map m.h5 --write --params-out p.json --query q --ground-truth g
expect_fail 108 "excludes" "$MAPTUNE" --map m.h5 --objective f1 --fitness ap --query q --ground-truth g
# The parameter file's folder is checked before any work (not after the whole search).
expect_fail 1 "params-out .*nodir/p.json: the folder .*nodir does not exist" \
  "$MAPTUNE" --map m.h5 --query q --ground-truth g --params-out "$TMP/nodir/p.json"
# Saved matches may not replace an input (the ground truth) or the parameter file.
expect_fail 1 "save-matches g: is an input of this run" \
  "$MAPTUNE" --map m.h5 --query q --ground-truth g --save-matches g
expect_fail 1 "save-matches p.json: also named by --params-out" \
  "$MAPTUNE" --map m.h5 --query q --ground-truth g --params-out p.json --save-matches p.json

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
grep -q "n_q sweep stopped at 15" "$TMP/err" || fail "the capped n_q sweep is not reported"
for f in summary.json f1_vs_vmin.png f1_vs_nq.png pr_curve.png weights.png; do
  [[ -s "$TMP/report/$f" ]] || fail "report lacks $f"
done
$PY - "$TMP/summary.json" "$TMP/p2.json" <<'EOF' || fail "summary or parameter file malformed"
import json, sys
s = json.load(open(sys.argv[1])); p = json.load(open(sys.argv[2]))
assert p["format"] == "mpr-matcher-params" and p["version"] == 1, p
assert set(p["weights"]) == {"gist/color", "ldb/color"}, p["weights"]
assert 3 <= p["n_q"] <= 15 and 0.1 - 1e-9 <= p["v_min"] <= 0.75 + 1e-9, p
assert abs(p["v_max"] * p["v_min"] - 1) < 1e-9 and 0 <= p["threshold"] < 1, p
assert s["params"]["n_q"] == p["n_q"] and s["params"]["weights"] == p["weights"]
r = s["result"]
# The calibrated decision's sweep stops at the null sample's longest honest window (20 - 5).
assert len(r["v_min_sweep"]) == 14 and len(r["n_q_sweep"]) == 13, len(r["n_q_sweep"])
assert r["n_q_sweep_capped"] == 15 and r["n_q_sweep"][-1]["n_q"] == 15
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

# Saved vote weights belong to the null sample they were weighed against: a map whose stored
# sample was redrawn (a wider exclusion) refuses them, naming both samples.
"$TOOLS/mapcalibrate" "$TMP/map.h5" -o "$TMP/wider.h5" --exclusion-frames 22 >/dev/null ||
  fail "mapcalibrate failed"
expect_fail 1 "null sample 'stored walk_length=40 exclusion_radius_frames=20.*exclusion_radius_frames=22" \
  "$MAPTUNE" --map "$TMP/wider.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" -q

# Saved stationary flags belong to the fraction they were recorded with (the matcher's
# default here, saved with them): a run with another refuses them, naming both; an
# out-of-range fraction is refused.
$PY - "$TMP/matches.json" <<'EOF' || fail "saved matches lack their stationary fraction"
import json, sys
assert json.load(open(sys.argv[1]))["stationary_fraction"] == 0.25
EOF
expect_fail 1 "recorded with stationary_fraction 0.25, this run's is 0.1 " \
  "$MAPTUNE" --map "$TMP/map.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" \
  --stationary-fraction 0.1 -q
expect_fail 1 "stationary_fraction = 1 must be in \[0, 1\)" \
  "$MAPTUNE" --map "$TMP/map.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" \
  --stationary-fraction 1 -q

# Tuned on a subset of the map's channels, the parameters are that subset's: said, since
# mapmatch fuses every channel unless told --channels.
"$MAPTUNE" --map "$TMP/map.h5" --query "$TMP/train.txt" --ground-truth "$TMP/gt_train.csv" \
  --channels gist/color "${SMALL[@]}" --params-out "$TMP/p_gist.json" -q >/dev/null \
  2>"$TMP/subset_err" || { cat "$TMP/subset_err" >&2; fail "maptune on a channel subset"; }
grep -q "tuned on a subset of the map's channels (gist/color): mapmatch fuses every channel of the map, also ldb/color" \
  "$TMP/subset_err" || { cat "$TMP/subset_err" >&2; fail "no channel-subset warning"; }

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
# maptune warns exactly when the tuned parameters do worse there than the stored ones.
$PY - "$TMP/eval.json" "$TMP/err" <<'EOF' || fail "held-apart warning"
import json, sys
rows = {r["label"]: r for r in json.load(open(sys.argv[1]))["evaluation"]["results"]}
worse = rows["tuned"]["at_threshold"]["f1"] < rows["map stored"]["at_threshold"]["f1"]
warned = "do worse than the map's stored ones" in open(sys.argv[2]).read()
assert worse == warned, (worse, warned)
EOF
# Evaluate a parameter file without tuning.
"$MAPTUNE" --map "$TMP/map.h5" --evaluate-params "$TMP/p2.json" --evaluate-on "$TMP/test.txt" \
  --evaluate-gt "$TMP/gt_test.csv" -q >"$TMP/eval2.json"
grep -q '"params file"' "$TMP/eval2.json" || fail "no params file row"
# ... one made for another map (a channel this map lacks) is refused, as by mapmatch --params.
printf '{"format": "mpr-matcher-params", "version": 1, "weights": {"cnn/color": 1.0}}\n' \
  >"$TMP/p_cnn.json"
expect_fail 1 "p_cnn.json: weights name channel 'cnn/color', which the map .*map.h5 does not have" \
  "$MAPTUNE" --map "$TMP/map.h5" --evaluate-params "$TMP/p_cnn.json" --evaluate-on "$TMP/test.txt" \
  --evaluate-gt "$TMP/gt_test.csv" -q

# --write stores the parameters in the map: a run that keeps everything reads them back.
cp "$TMP/map.h5" "$TMP/map_w.h5"
"$MAPTUNE" --map "$TMP/map_w.h5" --load-matches "$TMP/matches.json" "${SMALL[@]}" --write -q \
  >"$TMP/w.json"
"$MAPTUNE" --map "$TMP/map_w.h5" --load-matches "$TMP/matches.json" --no-weight-search \
  --no-v-sweep --no-n-q-sweep --keep-threshold -q >"$TMP/r.json"
$PY - "$TMP/w.json" "$TMP/r.json" "$TMP/p2.json" <<'EOF' || fail "written map parameters differ"
import json, os, sys
w, r, p = [json.load(open(f)) for f in sys.argv[1:]]
assert w["outputs"]["map"].endswith("map_w.h5")
assert w["map"]["stored_params"]["n_q"] == 10  # Before writing: the paper default.
assert r["map"]["stored_params"] == w["params"], (r["map"]["stored_params"], w["params"])
assert r["params"] == w["params"]
# The summary's parameters name the revision of their confidence threshold, which the
# parameter file keeps in its provenance.
assert w["params"]["decision_revision"] == int(os.environ["REV"]), w["params"]
pp = dict(p); prov = pp.pop("provenance"); pp.pop("format"); pp.pop("version")
pp["decision_revision"] = prov["decision_revision"]
assert pp == w["params"], (pp, w["params"])
EOF
# Off-route training: a map of the first half of the reference walk (frames 0..55), the whole
# query walk; ground truth rows of the second half list no map frame (not in map).
OFF="$TMP/off"
mkdir -p "$OFF"
awk -v d="$CORRIDOR" 'NR<=56 {print d "/" $0}' "$CORRIDOR/ref.txt" >"$OFF/ref_half.txt"
awk -v d="$CORRIDOR" '{print d "/" $0}' "$CORRIDOR/query.txt" >"$OFF/query.txt"
awk -F, '/^#/ {next} {n = split($2, a, " "); out = ""
  for (k = 1; k <= n; ++k) if (a[k] < 56) out = out (out == "" ? "" : " ") a[k]
  print $1 "," out}' "$CORRIDOR/gt_vprbench_pm2.csv" >"$OFF/gt.csv"
"$MAPBUILD" --traversal "$OFF/ref_half.txt" -o "$OFF/half.h5" --channels gist/color,ldb/color \
  --threads 2 -q
OFFQ=(--query "$OFF/query.txt" --ground-truth "$OFF/gt.csv" --tolerance 0)
GOAL=(--objective inmap-recall-at-precision --min-precision 0.9 --n-q-range 3:12)
expect_fail 1 "decision.*sometimes" "$MAPTUNE" --map "$OFF/half.h5" "${OFFQ[@]}" \
  --decision sometimes
expect_fail 1 "objective" "$MAPTUNE" --map "$OFF/half.h5" "${OFFQ[@]}" --objective best
"$MAPTUNE" --map "$OFF/half.h5" "${OFFQ[@]}" "${SMALL[@]}" "${GOAL[@]}" \
  --save-matches "$OFF/m.json" --params-out "$OFF/p.json" >"$OFF/tune.json" 2>"$OFF/err" ||
  { cat "$OFF/err" >&2; fail "off-route tuning failed"; }
# Outputs come after the held-apart walks: a bad evaluation walk (ground truth beyond the map)
# fails the run with nothing written and the map untouched (they were written before).
awk -F, '{print $1 ",999"}' "$OFF/gt.csv" >"$OFF/gt_beyond.csv"
cp "$OFF/half.h5" "$OFF/half_w.h5"
before=$(md5sum <"$OFF/half_w.h5")
for out in "--params-out $OFF/never.json" --write; do
  # shellcheck disable=SC2086  # $out is one option, or an option and its value
  expect_fail 1 "gt_beyond.csv:1: .*999" "$MAPTUNE" --map "$OFF/half_w.h5" \
    --load-matches "$OFF/m.json" "${SMALL[@]}" "${GOAL[@]}" --tolerance 0 $out \
    --evaluate-on "$OFF/query.txt" --evaluate-gt "$OFF/gt_beyond.csv"
done
[[ ! -e "$OFF/never.json" ]] || fail "a failed evaluation left the tuned parameter file"
[[ "$(md5sum <"$OFF/half_w.h5")" == "$before" ]] || fail "a failed evaluation rewrote the map"
# Saved matches belong to their map: another map of as many frames and segments (the other
# half of the reference walk) refuses them (its frame ids differ).
awk -v d="$CORRIDOR" 'NR>55 {print d "/" $0}' "$CORRIDOR/ref.txt" >"$OFF/ref_other.txt"
"$MAPBUILD" --traversal "$OFF/ref_other.txt" -o "$OFF/other.h5" --channels gist/color,ldb/color \
  --threads 2 -q
expect_fail 1 "m.json: the saved matches were computed on another map" "$MAPTUNE" \
  --map "$OFF/other.h5" --load-matches "$OFF/m.json" "${SMALL[@]}"
# A report folder that cannot be made (its parent is a file) fails before any work, the map
# untouched (the map was written before the report).
echo x >"$OFF/afile"
expect_fail 1 "afile/rep: the report folder cannot be made" "$MAPTUNE" --map "$OFF/half_w.h5" \
  --load-matches "$OFF/m.json" "${SMALL[@]}" --write --report "$OFF/afile/rep"
[[ "$(md5sum <"$OFF/half_w.h5")" == "$before" ]] || fail "a failed report rewrote the map"
# Training walks without an in-map query: nothing to tune for, said so.
awk -F, '{print $1 ","}' "$OFF/gt.csv" >"$OFF/gt_none.csv"
expect_fail 1 "the training walks hold no in-map query" "$MAPTUNE" --map "$OFF/half.h5" \
  --query "$OFF/query.txt" --ground-truth "$OFF/gt_none.csv" --tolerance 0 "${SMALL[@]}"
# The report's files are outputs too: a parameter file among them is refused before any work.
mkdir -p "$OFF/rep"
expect_fail 1 "--report .*rep/summary.json: also named by --params-out" "$MAPTUNE" --map "$OFF/half.h5" \
  --load-matches "$OFF/m.json" "${SMALL[@]}" --report "$OFF/rep" --params-out "$OFF/rep/summary.json"
expect_fail 105 "--gnss-radius-m: '-5' must be a finite number > 0" "$MAPTUNE" \
  --map "$OFF/half.h5" --load-matches "$OFF/m.json" --gnss-radius-m -5
# The strictest limit, no false alarm at all, is one no number of off-route training queries
# can show: the low-threshold warning is given (it was not, at 0).
"$MAPTUNE" --map "$OFF/half.h5" --load-matches "$OFF/m.json" "${SMALL[@]}" "${GOAL[@]}" \
  --tolerance 0 --max-false-alarm-rate 0 -q >/dev/null 2>"$OFF/fa0_err" || fail "maptune at FA 0"
grep -q "no number of them shows a rate of 0" "$OFF/fa0_err" ||
  { cat "$OFF/fa0_err" >&2; fail "no low-threshold warning at --max-false-alarm-rate 0"; }
# The gate is in the saved best matches: another radius is refused, not ignored.
expect_fail 1 "m.json: the saved matches were recorded with a 15 m GNSS gate, this run asks for 60 m" \
  "$MAPTUNE" --map "$OFF/half.h5" --load-matches "$OFF/m.json" --gnss-radius-m 60 -q
# The tuned parameters evaluated on the training walk by maptune and matched by mapmatch.
"$MAPTUNE" --map "$OFF/half.h5" --evaluate-params "$OFF/p.json" --evaluate-on "$OFF/query.txt" \
  --evaluate-gt "$OFF/gt.csv" --evaluate-tolerance 0 -q >"$OFF/eval.json"
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --ground-truth "$OFF/gt.csv" \
  --tolerance 0 --params "$OFF/p.json" --json >"$OFF/match.json" 2>/dev/null
# The stationary test the parameters were tuned with is recorded with them (it is not a map
# parameter); a matcher run with another one is told.
$PY -c "import json,sys; assert json.load(open(sys.argv[1]))['provenance']['stationary_fraction'] == 0.25" \
  "$OFF/p.json" || fail "params file lacks its stationary fraction"
# ...and so is the revision of the calibrated decision it was tuned under: a file without it
# (tuned before the track, docs/decision.md step 12) or with an older one is flagged.
$PY -c "import json,os,sys; assert json.load(open(sys.argv[1]))['provenance']['decision_revision'] == int(os.environ['REV'])" \
  "$OFF/p.json" || fail "params file lacks its decision revision"
$PY - "$OFF/p.json" "$OFF/p_old.json" <<'PY'
import json, sys
p = json.load(open(sys.argv[1]))
del p["provenance"]["decision_revision"]
json.dump(p, open(sys.argv[2], "w"))
PY
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --params "$OFF/p_old.json" -q \
  >/dev/null 2>"$OFF/rev_err" || fail "mapmatch --params (an older file)"
grep -q "p_old.json was tuned under an earlier calibrated decision (before revision 12); this one is revision $REV" \
  "$OFF/rev_err" || { cat "$OFF/rev_err" >&2; fail "no warning for a file tuned before the track"; }
# A file tuned under revision 12 (the track without its progress rule) is flagged too.
$PY - "$OFF/p.json" "$OFF/p_12.json" <<'PY'
import json, sys
p = json.load(open(sys.argv[1]))
p["provenance"]["decision_revision"] = 12
json.dump(p, open(sys.argv[2], "w"))
PY
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --params "$OFF/p_12.json" -q \
  >/dev/null 2>"$OFF/rev_err" || fail "mapmatch --params (a revision-12 file)"
grep -q "p_12.json was tuned under an earlier calibrated decision (revision 12); this one is revision $REV" \
  "$OFF/rev_err" || { cat "$OFF/rev_err" >&2; fail "no warning for a file of revision 12"; }
# Its threshold unused (given on the command line), the file's revision does not matter.
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --params "$OFF/p_old.json" -q \
  --confidence-threshold 0.97 >/dev/null 2>"$OFF/rev_err" || fail "mapmatch --params (threshold given)"
! grep -q "calibrated decision" "$OFF/rev_err" || fail "a revision warning for an unused threshold"
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --params "$OFF/p.json" -q \
  --stationary-fraction 0.1 >/dev/null 2>"$OFF/sf_err" || fail "mapmatch --stationary-fraction 0.1"
grep -q "p.json was tuned with --stationary-fraction 0.25, but this run uses 0.1" "$OFF/sf_err" ||
  { cat "$OFF/sf_err" >&2; fail "no warning for another stationary fraction"; }
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --params "$OFF/p.json" -q \
  >/dev/null 2>"$OFF/sf_err" || fail "mapmatch --params"
! grep -q "stationary-fraction" "$OFF/sf_err" || fail "a warning for the same stationary fraction"
! grep -q "earlier calibrated decision" "$OFF/sf_err" || fail "a warning for the current revision"
# A parameter file with a window longer than the map's null sample serves (n_q 20 > 20 - 5):
# the matcher draws a wider sample, so maptune records the walk again against it, and its row
# equals mapmatch's figures.
$PY -c "import json,sys; p=json.load(open(sys.argv[1])); p['n_q']=20; json.dump(p, open(sys.argv[2],'w'))" \
  "$OFF/p.json" "$OFF/p20.json"
"$MAPTUNE" --map "$OFF/half.h5" --evaluate-params "$OFF/p20.json" --evaluate-on "$OFF/query.txt" \
  --evaluate-gt "$OFF/gt.csv" --evaluate-tolerance 0 -q >"$OFF/eval20.json" ||
  fail "evaluating an n_q 20 parameter file failed"
"$TOOLS/mapmatch" --map "$OFF/half.h5" --query "$OFF/query.txt" --ground-truth "$OFF/gt.csv" \
  --tolerance 0 --params "$OFF/p20.json" --json >"$OFF/match20.json" 2>/dev/null
$PY - "$OFF" <<'EOF' || fail "maptune's n_q 20 row differs from mapmatch"
import json, sys
d = sys.argv[1]
ev, match = [json.load(open(f"{d}/{n}.json")) for n in ("eval20", "match20")]
rows = {r["label"]: r for r in ev["evaluation"]["results"]}
row = rows["params file"]
assert row["null_sample"].startswith("drawn walk_length=80 exclusion_radius_frames=25"), row
assert rows["map stored"]["null_sample"].startswith("stored walk_length=40"), rows["map stored"]
t = row["at_threshold"]
for k in ("tp", "fp", "fn", "tn", "false_alarms", "inmap_precision", "inmap_recall"):
    assert t[k] == match[k], (k, t[k], match[k])
EOF
# --write stores the confidence threshold; mapmatch then uses it without --params.
cp "$OFF/half.h5" "$OFF/half_w.h5"
"$MAPTUNE" --map "$OFF/half_w.h5" --load-matches "$OFF/m.json" "${SMALL[@]}" "${GOAL[@]}" \
  --tolerance 0 --write -q >"$OFF/w.json"
"$TOOLS/mapmatch" --map "$OFF/half_w.h5" --query "$OFF/query.txt" --ground-truth "$OFF/gt.csv" \
  --tolerance 0 --json >"$OFF/match_w.json" 2>"$OFF/match_w_err"
! grep -q "calibrated decision" "$OFF/match_w_err" || fail "a revision warning for a map just tuned"
"$TOOLS/mapinfo" "$OFF/half_w.h5" --json >"$OFF/info.json"
# The stored threshold records the decision's revision; a map whose threshold was written
# before it was recorded, or under revision 12, is flagged when its threshold is used.
$PY - "$OFF/half_w.h5" "$OFF/half_norev.h5" "$OFF/half_rev12.h5" <<'EOF' || fail "revision maps"
import os, shutil, sys
import h5py
with h5py.File(sys.argv[1], "r") as f:
    assert f["matcher"].attrs["decision_revision"] == int(os.environ["REV"]), dict(f["matcher"].attrs)
for dst, rev in ((sys.argv[2], None), (sys.argv[3], 12)):
    shutil.copy(sys.argv[1], dst)
    with h5py.File(dst, "r+") as f:
        del f["matcher"].attrs["decision_revision"]
        if rev is not None:
            f["matcher"].attrs.create("decision_revision", rev, dtype="int32")
EOF
for case in "norev:(revision 13 or earlier: maps stored no revision then)" \
  "rev12:(revision 12)"; do
  "$TOOLS/mapmatch" --map "$OFF/half_${case%%:*}.h5" --query "$OFF/query.txt" -q >/dev/null \
    2>"$OFF/rev_map_err" || fail "mapmatch on the ${case%%:*} map"
  grep -qF "the confidence threshold stored in $OFF/half_${case%%:*}.h5 was chosen under an earlier calibrated decision ${case#*:}; this one is revision $REV" \
    "$OFF/rev_map_err" || { cat "$OFF/rev_map_err" >&2; fail "no warning for the ${case%%:*} map"; }
  "$TOOLS/mapmatch" --map "$OFF/half_${case%%:*}.h5" --query "$OFF/query.txt" -q \
    --confidence-threshold 0.97 >/dev/null 2>"$OFF/rev_map_err" || fail "mapmatch (threshold given)"
  ! grep -q "calibrated decision" "$OFF/rev_map_err" || fail "a warning for an unused stored threshold"
done
# A file tuned for the paper decision carries the map's calibrated threshold, and with it the
# revision the map recorded; used under the calibrated decision, that revision is checked too.
"$MAPTUNE" --map "$OFF/half_rev12.h5" --load-matches "$OFF/m.json" "${SMALL[@]}" \
  --decision paper --tolerance 0 --params-out "$OFF/p_paper.json" -q >/dev/null 2>&1 ||
  fail "maptune --decision paper"
$PY -c "import json,sys; p=json.load(open(sys.argv[1])); v=p['provenance']; assert v['decision'] == 'paper' and v['decision_revision'] == 12 and 'confidence_threshold' in p, v" \
  "$OFF/p_paper.json" || fail "a paper-tuned file lacks its map threshold's revision"
"$TOOLS/mapmatch" --map "$OFF/half_rev12.h5" --query "$OFF/query.txt" --params "$OFF/p_paper.json" \
  -q >/dev/null 2>"$OFF/rev_err" || fail "mapmatch --params (a paper-tuned file)"
grep -qF "p_paper.json's confidence threshold (its map's) was chosen under an earlier calibrated decision (revision 12); this one is revision $REV" \
  "$OFF/rev_err" || { cat "$OFF/rev_err" >&2; fail "no revision warning for a paper-tuned file"; }
grep -qF "p_paper.json was tuned for the paper decision, but this run uses the calibrated one (--decision paper applies its tuned threshold; this run uses the calibrated threshold it carries from its map)" \
  "$OFF/rev_err" || { cat "$OFF/rev_err" >&2; fail "no decision warning for a paper-tuned file"; }
# ...and from a map that recorded none, the file records none either: flagged as unrecorded.
"$MAPTUNE" --map "$OFF/half_norev.h5" --load-matches "$OFF/m.json" "${SMALL[@]}" \
  --decision paper --tolerance 0 --params-out "$OFF/p_paper0.json" -q >/dev/null 2>&1 ||
  fail "maptune --decision paper (a map without a revision)"
"$TOOLS/mapmatch" --map "$OFF/half_norev.h5" --query "$OFF/query.txt" \
  --params "$OFF/p_paper0.json" -q >/dev/null 2>"$OFF/rev_err" || fail "mapmatch --params (paper)"
grep -qF "p_paper0.json's confidence threshold (its map's) was chosen under an unrecorded revision of the calibrated decision; this one is revision $REV" \
  "$OFF/rev_err" || { cat "$OFF/rev_err" >&2; fail "no warning for an unrecorded revision"; }
$PY - "$OFF" <<'EOF' || fail "maptune and mapmatch disagree on the off-route walk"
import json, os, sys
d = sys.argv[1]
tune, ev, match, w, match_w, info, p = [json.load(open(f"{d}/{n}.json")) for n in
                                          ("tune", "eval", "match", "w", "match_w", "info", "p")]
assert tune["decision"] == "calibrated", tune["decision"]
assert tune["training"][0]["queries"] == 111 and tune["training"][0]["queries_in_map"] < 111
chosen = tune["result"]["chosen"]
assert chosen["precision"] >= 0.9 and chosen["inmap_recall"] > 0, chosen
# The in-map objective keeps the off-route goal (--max-false-alarm-rate, default 0.02).
assert chosen["false_alarm_rate"] <= 0.02, chosen
assert 0 <= p["confidence_threshold"] < 1 and p["confidence_threshold"] == chosen["threshold"], p
row = [r for r in ev["evaluation"]["results"] if r["label"] == "params file"][0]
assert row["decision"] == "calibrated" and row["threshold"] == p["confidence_threshold"], row
t = row["at_threshold"]
for k in ("tp", "fp", "fn", "tn", "precision", "recall", "f1", "false_alarms",
          "false_alarm_rate", "inmap_precision", "inmap_recall"):
    assert t[k] == match[k], (k, t[k], match[k])
    assert chosen[k] == match[k], (k, chosen[k], match[k])  # Training walk = this walk.
walk = tune["training"][0]
assert match["num_not_in_map"] == walk["queries"] - walk["queries_in_map"] > 50, (match, walk)
assert w["params"]["confidence_threshold"] == p["confidence_threshold"], (w["params"], p)
# Evaluating the file: its threshold's revision, from its provenance.
assert ev["params"]["decision_revision"] == p["provenance"]["decision_revision"], ev["params"]
assert info["matcher"]["confidence_threshold"] == p["confidence_threshold"], info["matcher"]
assert info["matcher"]["decision_revision"] == int(os.environ["REV"]), info["matcher"]
for k in ("tp", "fp", "fn", "tn", "false_alarms"):
    assert match_w[k] == match[k], (k, match_w[k], match[k])
EOF

# Tuned on too few off-route training queries, the parameters do worse on held-apart walks
# than the stored ones, and maptune says so (found by a trial). Gardens Point: a map of two
# parts of day_left (0..59, 120..199), training on day_right 0..99, evaluation on 100..199.
GP="$DATA/gardens_point"
need_dataset "$GP/day_left.txt"
W="$TMP/worse"
mkdir -p "$W"
awk -v d="$GP" 'NR<=60 {print d "/" $0}' "$GP/day_left.txt" >"$W/seg_a.txt"
awk -v d="$GP" 'NR>120 {print d "/" $0}' "$GP/day_left.txt" >"$W/seg_b.txt"
awk -v d="$GP" 'NR<=100 {print d "/" $0}' "$GP/day_right.txt" >"$W/qa.txt"
awk -v d="$GP" 'NR>100 {print d "/" $0}' "$GP/day_right.txt" >"$W/qb.txt"
awk 'BEGIN {for (i = 0; i < 100; ++i) print i "," (i < 60 ? i : "")}' >"$W/gta.csv"
awk 'BEGIN {for (i = 0; i < 100; ++i) print i "," (i < 20 ? "" : i + 40)}' >"$W/gtb.csv"
"$MAPBUILD" --traversal "$W/seg_a.txt" --traversal "$W/seg_b.txt" -o "$W/gap.h5" \
  --channels gist/color,ldb/color --threads 2 -q
# --write refused when the held-apart walks show the tuned parameters less safe: trained on the
# in-map part of the training walk alone (no off-route query, so the tuner sees no cost in a
# low threshold), held apart on the other walk with its 20 off-route queries.
head -n 60 "$W/qa.txt" >"$W/qa_in.txt"
head -n 60 "$W/gta.csv" >"$W/gta_in.csv"
cp "$W/gap.h5" "$W/gap_r.h5"
before_r=$(md5sum <"$W/gap_r.h5")
expect_fail 1 "--write refused, the map is unchanged: on the held-apart walks the tuned parameters report" \
  "$MAPTUNE" --map "$W/gap_r.h5" --query "$W/qa_in.txt" --ground-truth "$W/gta_in.csv" \
  "${SMALL[@]}" --objective inmap-recall-at-precision --threads 2 --write \
  --evaluate-on "$W/qb.txt" --evaluate-gt "$W/gtb.csv"
[[ "$(md5sum <"$W/gap_r.h5")" == "$before_r" ]] || fail "an unsafe tuning was written into the map"
# With --write: the map is written only if the held-apart walks show the tuned parameters as
# safe as the stored ones (false alarms, in-map precision); the report is written either way.
cp "$W/gap.h5" "$W/gap_w.h5"
before_w=$(md5sum <"$W/gap_w.h5")
rc=0
"$MAPTUNE" --map "$W/gap_w.h5" --query "$W/qa.txt" --ground-truth "$W/gta.csv" \
  --objective inmap-recall-at-precision --population 100 --generations 20 --restarts 3 \
  --threads 2 --evaluate-on "$W/qb.txt" --evaluate-gt "$W/gtb.csv" -q --write --report "$W/rep" \
  >/dev/null 2>"$W/err" || rc=$?
state=changed
[[ "$(md5sum <"$W/gap_w.h5")" == "$before_w" ]] && state=same
$PY - "$W/rep/summary.json" "$rc" "$W/err" "$state" <<'EOF' ||
import json, sys
j, rc, err, map_state = json.load(open(sys.argv[1])), int(sys.argv[2]), open(sys.argv[3]).read(), sys.argv[4]
rows = {r["label"]: r["at_threshold"] for r in j["evaluation"]["results"]}
t, s = rows["tuned"], rows["map stored"]
fa_t, fa_s = t["false_alarm_rate"] or 0, s["false_alarm_rate"] or 0
p_t, p_s = t["inmap_precision"], s["inmap_precision"]
unsafe = (fa_t > fa_s and fa_t > 0.02) or (p_t is not None and p_s is not None and p_t < p_s and p_t < 0.98)
if unsafe:
    assert rc == 1 and "--write refused, the map is unchanged" in err and map_state == "same", (rc, err, map_state)
else:
    assert rc == 0 and map_state == "changed", (rc, err, map_state)
EOF
  { cat "$W/err" >&2; fail "--write against the held-apart walks' safety"; }
# Without --write: it succeeds, and warns that the tuned parameters do worse.
"$MAPTUNE" --map "$W/gap.h5" --query "$W/qa.txt" --ground-truth "$W/gta.csv" \
  --objective inmap-recall-at-precision --population 100 --generations 20 --restarts 3 \
  --threads 2 --evaluate-on "$W/qb.txt" --evaluate-gt "$W/gtb.csv" -q >"$W/tune.json" 2>"$W/err" ||
  { cat "$W/err" >&2; fail "tuning on the two-part map failed"; }
grep -q "do worse than the map's stored ones (in-map recall" "$W/err" ||
  { cat "$W/err" >&2; fail "no warning for tuned parameters worse than the stored ones"; }
$PY - "$W/tune.json" "$W/err" <<'EOF' || fail "two-part map: warning without cause, or missing"
import json, sys
j = json.load(open(sys.argv[1]))
err = open(sys.argv[2]).read()
rows = {r["label"]: r for r in j["evaluation"]["results"]}
assert rows["tuned"]["at_threshold"]["inmap_recall"] < rows["map stored"]["at_threshold"]["inmap_recall"]
# 40 off-route training queries cannot show a false-alarm rate <= 0.02 (it takes 149): a
# threshold below 0.98, the calibration's own guarantee, is warned about.
t = j["params"]["confidence_threshold"]
assert ("is below 0.9800" in err) == (t < 0.98), (t, err)
fa = {k: rows[k]["at_threshold"]["false_alarm_rate"] for k in ("tuned", "map stored")}
assert ("report" in err and "of the off-route queries" in err) == (fa["tuned"] > fa["map stored"] and fa["tuned"] > 0.02), (fa, err)
EOF

# A missing map is an error naming it; nothing is written.
expect_fail 1 "nomap.h5" "$MAPTUNE" --map "$TMP/nomap.h5" --load-matches "$TMP/matches.json" \
  --params-out "$TMP/never.json"
[[ ! -e "$TMP/never.json" ]] || fail "output written despite an error"
# Gated walks: a parameter set is scored with its own gate radius, as mapmatch with it gates
# (the walks were recorded at the run's radius, and every set was scored there: a parameter
# file's 250 m, the map's stored 500 m under a run at 100 m). The run's --gnss-radius-m, given,
# wins over a file's, as in mapmatch. The bundled Nordland example: real GPS, the winter side
# with seeded noise (as examples/run_demo.sh).
NX="${MPR_SOURCE_DIR:?}/examples/nordland"
G="$TMP/gated"
mkdir -p "$G"
"$TOOLS/mapimport" --images "$NX/summer.txt" --gnss "$NX/gps_summer.csv" --name summer \
  -o "$G/summer.csv" >/dev/null
"$TOOLS/mapimport" --images "$NX/winter.txt" --gnss "$NX/gps_winter.csv" --name winter \
  --gnss-noise-m 10 --noise-seed 7 --noise-correlation-s 60 --frame-interval-s 10 \
  -o "$G/winter.csv" >/dev/null
"$MAPBUILD" --traversal "$G/summer.csv" -o "$G/n.h5" --channels gist/color --image-size 64x32 \
  --gist-internal-width 64 --gist-internal-height 32 --gnss-radius-m 500 -q
printf '{"format": "mpr-matcher-params", "version": 1, "gnss_radius_m": 250}\n' >"$G/p250.json"
for radius in file 100; do
  "$MAPTUNE" --map "$G/n.h5" --evaluate-params "$G/p250.json" --evaluate-on "$G/winter.csv" \
    --evaluate-gt "$NX/gt.csv" --evaluate-tolerance 2 \
    $([ $radius = 100 ] && echo --gnss-radius-m 100) -q >"$G/eval_$radius.json"
done
"$TOOLS/mapmatch" --map "$G/n.h5" --query "$G/winter.csv" --ground-truth "$NX/gt.csv" \
  --tolerance 2 --params "$G/p250.json" --json >"$G/match_p250.json" 2>/dev/null
"$TOOLS/mapmatch" --map "$G/n.h5" --query "$G/winter.csv" --ground-truth "$NX/gt.csv" \
  --tolerance 2 --params "$G/p250.json" --gnss-radius-m 100 --json >"$G/match_p100.json" \
  2>/dev/null
"$TOOLS/mapmatch" --map "$G/n.h5" --query "$G/winter.csv" --ground-truth "$NX/gt.csv" \
  --tolerance 2 --json >"$G/match_stored.json" 2>/dev/null
$PY - "$G" <<'EOF' || fail "maptune's gated rows differ from mapmatch"
import json, sys
d = sys.argv[1]
def rows(run):
    return {r["label"]: r for r in json.load(open(f"{d}/eval_{run}.json"))["evaluation"]["results"]}
for run, label, name, radius in (("file", "params file", "p250", 250),
                                 ("file", "map stored", "stored", 500),
                                 ("100", "params file", "p100", 100),
                                 ("100", "map stored", "stored", 500)):
    row, match = rows(run)[label], json.load(open(f"{d}/match_{name}.json"))
    assert row["gnss_radius_m"] == radius, (run, label, row["gnss_radius_m"])
    for k in ("tp", "fp", "fn", "tn", "false_alarms"):
        assert row["at_threshold"][k] == match[k], (run, label, k, row["at_threshold"][k], match[k])
assert rows("100")["paper defaults"]["gnss_radius_m"] == 100
EOF
echo "maptune tests passed"
