#!/usr/bin/env bash
# Off-route safety on real data (tests/tools/offroute_eval.py): maps of part of Gardens Point
# day_left, queried with the whole of day_right. With the default (calibrated) decision a walker
# who leaves the mapped part (half), detours through a gap (gap), joins it late (last) or turns
# off the route while the map goes on (leave_mid: the window's last in-map votes line up with
# map places ahead of a walker who is no longer there) or stands still off it (stand_off)
# gets "not in map": false-alarm rate <= 2% and in-map precision >= 0.98 on each, the walker
# who keeps leaving and rejoining (alternate: 1 false alarm of 94 measured, 3 before a walker
# lost for two queries had to be found again from what they saw since, docs/decision.md step
# 15) included, and a walker going the route the other way (back) is told at most 1 wrong
# place (none measured: the window is refused as going against the map's direction); so does
# a walker
# with a GNSS receiver who walks back on a parallel path 8 m beside the mapped half (beside:
# derived fixes, every off-route query has map frames in its gate and must be refused from the
# visual evidence), and so does a map that shows every place twice (twice: the half and a
# derived night survey of it with second-pass fixes, queries without fixes; twice_gated: the
# same map queried with fixes, where every gate on the mapped half holds both surveys' frames;
# twice_beside: the same map and the beside walker, every off-route query gated onto both
# surveys' frames), and so does a circuit recorded as one walk (loop: the half, then a derived
# dusk revisit of its first 15% at the same places, one segment, queries without fixes: the
# revisit must be told from the walk by position, or the map certifies nothing). In-map recall
# is held near its measured level (floors 0.02-0.06 below it; docs/decision.md:
# 0.867 / 0.900 / 0.867 / 0.920 / 0.867 / 0.333 / 0.848 / 0.752 / 0.552 / 0.552 / 0.552), so
# a decision that buys safety by going mute shows; on the half map part of that recall comes
# from queries that continue a placed walker's track (continues_track: the map's end, where one
# query's window alone is not convincing), and every ungated report has a vote of the query
# itself near its place weighing at least 0.1 (kMinSupportVoteWeight). The paper's fixed threshold reports most off-route
# queries where the visual evidence must refuse them (shown, so the comparison stays measured; on
# twice_gated every off-route query has an empty gate). The threshold was chosen on this dataset;
# other datasets are reported by the same script (docs/decision.md), not asserted.
#   $1 tools dir
source "$(dirname "$0")/lib.sh"
BIN="$1"
need_dataset "$DATA/gardens_point/day_left.txt" "$DATA/gardens_point/day_right.txt"
$PY "$(dirname "$0")/offroute_eval.py" "$BIN" "$DATA" --datasets gardens_point \
  --recipes half,gap,last,leave_mid,stand_off,alternate,back,beside,twice,twice_gated,twice_beside,loop \
  --json "$TMP/rows.json" --work "$TMP"
$PY - "$TMP/rows.json" "$TMP" <<'PY'
import bisect, json, sys
import h5py
rows = json.load(open(sys.argv[1]))
tmp = sys.argv[2]
bad = []
for r in rows:
    tag = f"{r['dataset']}/{r['recipe']}/{r['decision']}"
    if r["decision"] == "calibrated":
        per_query = [json.loads(l)
                     for l in open(f"{tmp}/{r['dataset']}_{r['recipe']}_calibrated.jsonl")]
        if not r["false_alarm_rate"] <= 0.02:
            bad.append(f"{tag}: false_alarm_rate {r['false_alarm_rate']} > 0.02")
        if r["recipe"] == "alternate":
            # Not vacuous: the walker who keeps leaving is lost (two unsupported queries in a
            # row) and judged on what they saw since, and is found again that way.
            if not any(x["lost"] for x in per_query):
                bad.append(f"{tag}: the walker was never lost")
            if not any(x["since_lost"] and x["outcome"] == "correct" for x in per_query):
                bad.append(f"{tag}: no right report while judged since a loss")
        if r["recipe"] == "back":
            # The route walked the other way: refused as a walk against the map's direction,
            # so what counts is the wrong places told (measured 0; 7 before that test, 1 before
            # the lost walker's rule).
            wrong = r["fp"] - r["false_alarms"]
            if wrong > 1:
                bad.append(f"{tag}: {wrong} wrong places told to a walker going the other way")
            # Not vacuous: the walk really goes against the map (most in-map windows say so).
            inmap = [x for x in per_query if x["gt_in_map"]]
            against = sum(bool(x["against_direction"]) for x in inmap)
            if against < len(inmap) // 2:
                bad.append(f"{tag}: only {against} of {len(inmap)} in-map queries went against "
                           "the map's direction")
            continue
        if r["inmap_precision"] is None or r["inmap_precision"] < 0.98:
            bad.append(f"{tag}: inmap_precision {r['inmap_precision']} < 0.98")
        floor = {"half": 0.85, "gap": 0.87, "last": 0.83, "leave_mid": 0.89, "stand_off": 0.83,
                 "alternate": 0.30, "beside": 0.80,
                 "twice": 0.72, "twice_gated": 0.49, "twice_beside": 0.49,
                 "loop": 0.53}[r["recipe"]]
        if r["inmap_recall"] < floor:
            bad.append(f"{tag}: inmap_recall {r['inmap_recall']} < {floor}")
        # Where the decision's own operating point meets the goals the hindsight figure was
        # computed under (mapmatch's JSON echoes them), the best threshold with hindsight can
        # only be as good or better.
        h = r["hindsight"]
        meets = (r["false_alarm_rate"] <= h["max_false_alarm_rate"] and
                 r["inmap_precision"] is not None and
                 r["inmap_precision"] >= h["min_inmap_precision"])
        if meets and (h["inmap_recall"] is None or h["inmap_recall"] < r["inmap_recall"]):
            bad.append(f"{tag}: hindsight in-map recall {h['inmap_recall']} < the decision's "
                       f"{r['inmap_recall']}")
        # Reports that only a track makes (their own window does not pass the threshold).
        carried = [x for x in per_query if x["status"] == "matched" and
                   not x["window_confidence"] > 0.97]
        if not all(x["continues_track"] for x in carried):
            bad.append(f"{tag}: a report below the threshold continues no track")
        if r["recipe"] == "half" and sum(x["outcome"] == "correct" for x in carried) < 5:
            # Not vacuous: the map's end is placed through the track (without it the half
            # map's in-map recall is 0.781, below its floor).
            bad.append(f"{tag}: fewer than 5 right reports continue a track")
        # Every ungated report (its own window's or a track's, which needs the query's own
        # confidence > 0): the query itself votes near the place with weight >= 0.1 (on the
        # maps of one survey, where no other survey's frame can show the place).
        if r["recipe"] not in ("twice", "twice_gated", "twice_beside", "loop"):
            with h5py.File(f"{tmp}/{r['dataset']}_{r['recipe']}.h5", "r") as f:
                starts = list(f["segments/first_frame"][()])
                radius = int(f["calibration"].attrs["rival_radius_frames"])
            seg = lambda frame: bisect.bisect_right(starts, frame) - 1
            for x in per_query:
                if x["status"] != "matched" or x["gated"]:
                    continue
                j = x["window_winner"]  # The support is the window's winner's.
                if not any(c["weight"] > 0 and c["frame"] >= 0 and seg(c["frame"]) == seg(j) and
                           abs(c["frame"] - j) <= radius and c["vote_weight"] >= 0.1
                           for c in x["channels"]):
                    bad.append(f"{tag}: query {x['query_index']} reported without a vote of "
                               "weight >= 0.1 near its window's winner")
                if x["best_frame"] not in (j, j - 1):
                    bad.append(f"{tag}: query {x['query_index']} told {x['best_frame']}, "
                               f"neither its window's winner {j} nor the frame before it")
        if any(x["continues_track"] for x in per_query if x["gated"]):
            bad.append(f"{tag}: a gated query continued a track")
        if r["recipe"] in ("beside", "twice_beside"):
            g = r["not_in_map_outcomes"]
            if g["gated_nonempty"] != r["num_not_in_map"]:
                bad.append(f"{tag}: only {g['gated_nonempty']} of {r['num_not_in_map']} "
                           "off-route queries had map frames in their gate")
        if r["recipe"] == "twice_gated":
            g = r["not_in_map_outcomes"]
            if g["empty_gate"] != r["num_not_in_map"]:
                bad.append(f"{tag}: {r['num_not_in_map'] - g['empty_gate']} off-route queries "
                           "had map frames in their gate (the walk leaves along its own track)")
    elif r["recipe"] != "twice_gated" and r["false_alarm_rate"] < 0.5:
        bad.append(f"{tag}: the paper's rule no longer reports most off-route queries "
                   f"({r['false_alarm_rate']}): re-measure and update docs/decision.md")
if bad:
    print("FAIL:\n  " + "\n  ".join(bad), file=sys.stderr)
    sys.exit(1)
print("OK: calibrated decision safe on the half, gap, last, leave_mid, stand_off, alternate, "
      "back, beside, twice, twice_gated, twice_beside and loop recipes")
PY
# maptune decides as mapmatch on the map of two surveys (the twice map: a query's vote in one
# survey supports the winner in the other; the tuner keeps the same-place rows of its walks'
# votes, recorded or loaded, and refuses to score without them): tuning from the recorded and
# from the saved matches gives one parameter file, and its figures by maptune equal mapmatch's.
TW="$TMP/gardens_point_twice"
TUNE=(--no-weight-search --v-min-values 0.4 --n-q-range 10:10 --tolerance 0 -q)
"$BIN/maptune" --map "$TW.h5" --query "${TW}_q.txt" --ground-truth "${TW}_gt.csv" "${TUNE[@]}" \
  --save-matches "$TMP/tw_m.json" --params-out "$TMP/tw_p.json" >/dev/null 2>&1 ||
  fail "maptune on the twice map"
"$BIN/maptune" --map "$TW.h5" --load-matches "$TMP/tw_m.json" "${TUNE[@]}" \
  --params-out "$TMP/tw_p2.json" >/dev/null 2>&1 || fail "maptune --load-matches on the twice map"
"$BIN/maptune" --map "$TW.h5" --evaluate-params "$TMP/tw_p.json" --evaluate-on "${TW}_q.txt" \
  --evaluate-gt "${TW}_gt.csv" --evaluate-tolerance 0 -q >"$TMP/tw_eval.json" 2>/dev/null ||
  fail "maptune --evaluate-params on the twice map"
"$BIN/mapmatch" --map "$TW.h5" --query "${TW}_q.txt" --ground-truth "${TW}_gt.csv" \
  --tolerance 0 --params "$TMP/tw_p.json" --json >"$TMP/tw_match.json" 2>/dev/null
$PY - "$TMP" <<'PY' || fail "maptune and mapmatch disagree on the twice map"
import json, sys
d = sys.argv[1]
ev, match, p1, p2 = [json.load(open(f"{d}/{n}.json"))
                     for n in ("tw_eval", "tw_match", "tw_p", "tw_p2")]
p1.pop("provenance")
p2.pop("provenance")
assert p1 == p2, (p1, p2)
t = {r["label"]: r for r in ev["evaluation"]["results"]}["params file"]["at_threshold"]
for k in ("tp", "fp", "fn", "tn", "false_alarms", "inmap_precision", "inmap_recall"):
    assert t[k] == match[k], (k, t[k], match[k])
assert match["tp"] > 50, match["tp"]  # Not vacuous.
PY
# The loop map as a file: mapinfo counts its revisits and calls its sample current (schema 1.5,
# same_place_loops); the same sample without the mark (as schema 1.4 wrote it) is outdated and
# mapcalibrate brings it back; a mark of another value is refused, naming it.
LOOP="$TMP/gardens_point_loop.h5"
"$BIN/mapinfo" "$LOOP" --json | $PY -c "
import json, sys
j = json.load(sys.stdin)
assert j['revisited_frames'] >= 40, j['revisited_frames']
c = j['calibration']
assert c['same_place_loops'] is True and c['current'] is True, c" || fail "mapinfo: loop map"
"$BIN/mapinfo" "$LOOP" | grep -q "^revisits: .* frames whose place their own segment shows again" \
  || fail "mapinfo text: no revisits line"
cp "$LOOP" "$TMP/old_loop.h5"
$PY -c "
import h5py, sys
with h5py.File(sys.argv[1], 'r+') as f:
    del f['calibration'].attrs['same_place_loops']
    f.attrs['schema_version_minor'] = 4" "$TMP/old_loop.h5"
"$BIN/mapinfo" "$TMP/old_loop.h5" --json | $PY -c "
import json, sys; c = json.load(sys.stdin)['calibration']
assert c['current'] is False and c['same_place_loops'] is False, c" || fail "a 1.4 sample on a loop map is current"
"$BIN/mapinfo" "$TMP/old_loop.h5" | grep -q "drawn without joining the places this map's segments show twice" \
  || fail "mapinfo: no outdated notice for the 1.4 sample"
"$BIN/mapcalibrate" "$TMP/old_loop.h5" >/dev/null || fail "mapcalibrate on the 1.4 loop map"
"$BIN/mapinfo" "$TMP/old_loop.h5" --json | $PY -c "
import json, sys; c = json.load(sys.stdin)['calibration']
assert c['current'] is True and c['same_place_loops'] is True, c" || fail "mapcalibrate did not bring the sample up to date"
cp "$LOOP" "$TMP/bad_loop.h5"
$PY -c "
import h5py, numpy as np, sys
with h5py.File(sys.argv[1], 'r+') as f:
    f['calibration'].attrs['same_place_loops'] = np.int32(7)" "$TMP/bad_loop.h5"
expect_fail 1 "same_place_loops.* = 7 must be 0 or 1" "$BIN/mapinfo" "$TMP/bad_loop.h5" --validate
