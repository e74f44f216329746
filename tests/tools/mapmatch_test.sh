#!/usr/bin/env bash
# mapmatch end to end on a small real map: Nordland summer (database, real GPS) against winter
# (query) from examples/nordland, GIST + LDB at 64x32. $1 = tools dir, $2 = make_match_test_map.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAKE_MAP="$2"
SRC="${MPR_SOURCE_DIR:?}"
EX="$SRC/examples/nordland"
T=$TMP
# These cases check the paper's decision rule (the calibrated default is tested by
# offroute_test.sh and the matcher unit tests).
printf '#!/bin/sh\nexec "%s" --decision paper "$@"\n' "$TOOLS/mapmatch" >"$TMP/mapmatch_paper"
chmod +x "$TMP/mapmatch_paper"
M="$TMP/mapmatch_paper"

expect_rc() {  # expect_rc CODE PATTERN -- command...
  local want="$1" pat="$2"; shift 3
  set +e
  "$@" >"$T/out" 2>"$T/err"
  local rc=$?
  set -e
  [[ $rc -eq $want ]] || { cat "$T/err" >&2; fail "exit $rc, expected $want: $*"; }
  grep -q -- "$pat" "$T/err" || { cat "$T/err" >&2; fail "stderr lacks '$pat': $*"; }
}

# --help
"$M" --help >"$TMP/help.txt" && grep -q -- "--ground-truth" "$TMP/help.txt" || fail "--help"

# The map (real descriptors, real GPS; the gate radius suits a train: 500 m).
"$MAKE_MAP" "$T/summer.h5" "$EX/summer.txt" "$EX/gps_summer.csv" 64 32 500 gist/color ldb/color

# Query manifest with the winter GPS (the same track as summer: this test checks the tool, not
# the accuracy of GNSS; frames without a fix stay empty, so they are matched ungated).
{
  echo "frame_id,color,lat_deg,lon_deg"
  awk -F, -v d="$EX" 'NR==FNR { if (FNR > 1) { lat[$1] = $2; lon[$1] = $3 }; next }
                      { print $1 "," d "/" $1 "," lat[$1] "," lon[$1] }' \
    "$EX/gps_winter.csv" "$EX/winter.txt"
} >"$T/winter.csv"

# 1. End to end with ground truth, --json, all outputs.
"$M" --map "$T/summer.h5" --query "$T/winter.csv" --ground-truth "$EX/gt.csv" --tolerance 5 \
  --output "$T/results.jsonl" --plot "$T/matrix.png" --pr-curve "$T/pr.png" --json -q \
  >"$T/eval.json"
"$PY" - "$T/eval.json" "$T/results.jsonl" <<'EOF'
import json, sys
e = json.load(open(sys.argv[1]))
for k in ["precision", "recall", "f1", "mean_error", "tp", "fp", "fn", "tn", "recall_at_1",
          "recall_at_5", "auc_pr", "recall_at_100p"]:
    assert k in e, k
assert e["tp"] + e["fp"] + e["fn"] + e["tn"] == 240, e
assert e["num_queries"] == 240
assert abs(e["precision"] - e["tp"] / (e["tp"] + e["fp"])) < 1e-12
# GNSS-gated GIST+LDB on this route: measured well above chance (1 in ~24 for +-5 frames).
assert e["precision"] > 0.8 and e["recall"] > 0.8, e
rows = [json.loads(l) for l in open(sys.argv[2])]
assert len(rows) == 240
assert [r["query_index"] for r in rows] == list(range(240))
assert all(r["status"] in ("matched", "not_in_map", "no_candidates") for r in rows)
gated = [r for r in rows if r["gated"]]
assert len(gated) > 200 and all(r["num_candidates"] < 240 for r in gated)
assert any(not r["has_fix"] and not r["gated"] for r in rows)  # Frames without a fix.
# With ground truth each row carries its outcome; their counts are the summary's.
count = lambda o: sum(r["outcome"] == o for r in rows)
assert count("correct") == e["tp"] and count("missed") == e["fn"], e
assert count("wrong_place") + count("false_alarm") == e["fp"], e
assert count("correct_rejection") == e["tn"] and count("false_alarm") == e["false_alarms"], e
for r in rows:
    assert r["outcome"] in ("correct", "wrong_place", "missed", "false_alarm",
                            "correct_rejection"), r
    assert r["gt_in_map"] == (r["outcome"] in ("correct", "wrong_place", "missed")), r
    if r["gt_in_map"] and r["status"] == "matched":
        assert r["error_frames"] >= 0 and (r["error_frames"] <= 5) == (r["outcome"] == "correct"), r
    else:
        assert r["error_frames"] is None, r
EOF
for png in matrix pr; do
  head -c 8 "$T/$png.png" | od -An -tx1 | grep -q "89 50 4e 47 0d 0a 1a 0a" || fail "$png.png"
done

# 2. Human-readable output and parameter overrides; without GNSS the result differs.
"$M" --map "$T/summer.h5" --query "$T/winter.csv" --ground-truth "$EX/gt.csv" -q \
  --weights "gist/color=1.5,ldb/color=0.8" --n-q 5 --v-min 0.5 --v-max 2 --threshold 0.2 \
  --gnss-radius-m 800 >"$T/human.txt"
grep -q "^  precision" "$T/human.txt" || fail "human output"
grep -q "recall@5" "$T/human.txt" || fail "human output recall@5"
grep -q "^  recall@10 " "$T/human.txt" || fail "human output recall@10"
grep -q 'frames from leaving the map until "not in map": ' "$T/human.txt" ||
  fail "human output: frames until not in map"
grep -q "frames from rejoining the map until a correct report: " "$T/human.txt" ||
  fail "human output: frames until relocalised"
"$M" --map "$T/summer.h5" --query "$T/winter.csv" --ground-truth "$EX/gt.csv" -q --no-gnss \
  --channels gist/color --json --output "$T/nognss.csv" >"$T/nognss.json"
"$PY" - "$T/nognss.json" "$T/eval.json" "$T/nognss.csv" <<'EOF'
import csv, json, sys
ungated, gated = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
assert ungated["fp"] > gated["fp"], (ungated, gated)   # Gating removes far-away false matches.
rows = list(csv.DictReader(open(sys.argv[3])))
assert len(rows) == 240 and all(r["gated"] == "0" for r in rows)
assert rows[0]["channel_frames"].startswith("gist/color=")
assert sum(r["outcome"] == "correct" for r in rows) == ungated["tp"], ungated
assert all(r["gt_in_map"] in ("0", "1") for r in rows)
# The paper's rule has no calibrated evidence: consensus empty, every vote weighs 1.
assert all(r["decision"] == "paper" and r["consensus"] == "" for r in rows)
assert all(r["channel_vote_weights"] == "gist/color=1" for r in rows), rows[5]
assert {r["search"] for r in rows} <= {"exact", "ann"}, {r["search"] for r in rows}
EOF
# The calibrated decision's evidence is in the CSV too, as in the JSON lines.
"$TOOLS/mapmatch" --map "$T/summer.h5" --query "$T/winter.csv" -q --no-gnss --channels gist/color \
  --output "$T/cal.csv" >/dev/null
"$PY" - "$T/cal.csv" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert len(rows) == 240 and all(r["decision"] == "calibrated" for r in rows)
voted = [r for r in rows if r["best_frame"] != "-1"]
assert voted and all(r["consensus"] != "" and r["confidence"] != "" for r in voted)
for r in voted:
    name, w = r["channel_vote_weights"].split("=")
    assert name == "gist/color" and 0 <= float(w) <= 1, r
    assert 0 <= float(r["channel_ratios"].split("=")[1]) <= 1, r
    assert r["null_gate_frames"] == "0" and r["segment_name"] != "", r
EOF

# 3. Streaming: each row is answered on stdout before the next one is written.
coproc MM { "$M" --map "$T/summer.h5" --stdin 2>"$T/stream.err"; }
TO=${MM[1]}
FROM=${MM[0]}
sed -n 1p "$T/winter.csv" >&$TO
for i in 2 3 4; do
  sed -n "${i}p" "$T/winter.csv" >&$TO
  read -r -t 60 line <&$FROM || fail "no answer to row $i"
  echo "$line" | "$PY" -c "import json,sys; r=json.loads(sys.stdin.read()); \
assert r['query_index'] == $((i - 2)), r; assert r['status'] == 'matched', r"
done
echo "bad,row" >&$TO
read -r -t 60 line <&$FROM || fail "no answer to a bad row"
echo "$line" | grep -q '"status":"error"' || fail "bad row: $line"
echo "$line" | grep -q 'stdin:5' || fail "bad row names the line: $line"
# An error row was decided by no rule and searched nothing.
echo "$line" | "$PY" -c "import json,sys; r=json.loads(sys.stdin.read()); \
assert r['decision'] is None and r['search'] is None, r" || fail "error row: $line"
MM_WAIT=$MM_PID
eval "exec ${TO}>&-"
# Every row was answered; the row that failed makes the run fail at the end, as for a query list.
rc=0
wait "$MM_WAIT" || rc=$?
[[ $rc -eq 1 ]] || fail "stream exit code $rc, expected 1 (one row failed)"
grep -q "1 stdin rows failed; first: stdin:5" "$T/stream.err" || { cat "$T/stream.err"; fail "stream failure summary"; }

# A stream without an end, stopped by SIGINT between rows: the rows answered are written to
# --output, the run ends normally and says why.
coproc MS { exec "$M" --map "$T/summer.h5" --stdin --output "$T/stopped.jsonl" 2>"$T/stop.err"; }
TO=${MS[1]}
FROM=${MS[0]}
MS_WAIT=$MS_PID
sed -n 1p "$T/winter.csv" >&$TO
for i in 2 3; do
  sed -n "${i}p" "$T/winter.csv" >&$TO
  read -r -t 60 line <&$FROM || fail "no answer to row $i before the stop"
done
# --output is put in place when the stream ends, not before (its rows go to a temporary file).
[ ! -e "$T/stopped.jsonl" ] || fail "--stdin --output appeared before the stream ended"
kill -INT "$MS_WAIT"
# A stream that did not stop fails, not hangs.
timeout 60 tail --pid="$MS_WAIT" -f /dev/null || { kill -KILL "$MS_WAIT"; fail "--stdin did not stop on SIGINT"; }
rc=0
wait "$MS_WAIT" || rc=$?
eval "exec ${TO}>&-"
[[ $rc -eq 0 ]] || { cat "$T/stop.err"; fail "stopped stream exit code $rc, expected 0"; }
grep -q "stdin stream stopped by SIGINT after 2 rows answered" "$T/stop.err" || { cat "$T/stop.err"; fail "stop message"; }
[ "$(wc -l <"$T/stopped.jsonl")" -eq 2 ] || fail "the rows answered before the stop were not written"
# A finished stream's --output holds what a query list's does, CSV and JSON lines alike.
for ext in csv jsonl; do
  "$M" --map "$T/summer.h5" --stdin --output "$T/streamed.$ext" <"$T/winter.csv" >/dev/null 2>&1 ||
    true  # (rows whose images are missing fail the run at the end, after every row)
  "$M" --map "$T/summer.h5" --query "$T/winter.csv" --output "$T/listed.$ext" -q >/dev/null 2>&1 ||
    true
  "$PY" - "$T/streamed.$ext" "$T/listed.$ext" <<'EOF' || fail "--stdin --output $ext differs from --query's"
import csv, json, sys
def rows(p):  # every field but the measured times
    if p.endswith(".csv"):
        r = list(csv.DictReader(open(p)))
    else:
        r = [json.loads(l) for l in open(p)]
    for x in r:
        x.pop("extraction_us"); x.pop("matching_us")
    return r
a, b = rows(sys.argv[1]), rows(sys.argv[2])
assert len(a) == len(b) > 10 and a == b, (len(a), len(b))
if sys.argv[1].endswith(".csv"):  # the same CSV header
    assert open(sys.argv[1]).readline() == open(sys.argv[2]).readline()
EOF
done
# Standard output failing mid-stream (its reader gone while SIGPIPE is ignored, as under
# systemd) stops the stream with an error, and --output still holds every row answered.
rm -f "$T/gone.jsonl"
rc=0
(trap '' PIPE; "$M" --map "$T/summer.h5" --stdin --output "$T/gone.jsonl" <"$T/winter.csv" \
  2>"$T/gone.err" | head -2 >/dev/null; exit "${PIPESTATUS[0]}") || rc=$?
[[ $rc -eq 1 ]] || { cat "$T/gone.err"; fail "stdout gone: exit $rc, expected 1"; }
grep -q "standard output: write failed.*--output holds the rows answered" "$T/gone.err" ||
  { cat "$T/gone.err"; fail "stdout gone: message"; }
[ "$(wc -l <"$T/gone.jsonl")" -ge 3 ] || fail "stdout gone: the rows answered were not written"

# 4. Bad inputs.
expect_rc 1 "missing.h5" -- "$M" --map "$T/missing.h5" --query "$T/winter.csv"
expect_rc 105 "CHANNEL=WEIGHT" -- "$M" --map "$T/summer.h5" --query "$T/winter.csv" --weights gist/color
expect_rc 1 "not enabled" -- "$M" --map "$T/summer.h5" --query "$T/winter.csv" -q \
  --weights "gist/infrared=1"
expect_rc 1 "v_max" -- "$M" --map "$T/summer.h5" --query "$T/winter.csv" -q --v-min 2 --v-max 1
expect_rc 1 "gist/depth" -- "$M" --map "$T/summer.h5" --query "$T/winter.csv" -q \
  --channels gist/depth
expect_rc 106 "--query" -- "$M" --map "$T/summer.h5"
expect_rc 108 "excludes" -- "$M" --map "$T/summer.h5" --stdin --json
expect_rc 1 "gt.csv" -- "$M" --map "$T/summer.h5" --query "$T/winter.csv" -q \
  --ground-truth "$T/gt.csv"
echo "0,0" >"$T/short_gt.csv"
expect_rc 1 "short_gt.csv" -- "$M" --map "$T/summer.h5" --query "$T/winter.csv" -q \
  --ground-truth "$T/short_gt.csv" --output "$T/failed.jsonl"
[[ ! -e "$T/failed.jsonl" ]] || fail "output written by a failed run"
# A map too short for its null sample (15 frames: each lies within the exclusion of every
# other): the calibrated decision can certify nothing there, and mapmatch says so up front.
awk -v d="$EX" 'NR<=15 {print d "/" $0}' "$EX/summer.txt" >"$T/tiny.txt"
"$MAKE_MAP" "$T/tiny.h5" "$T/tiny.txt" - 64 32 500 gist/color ldb/color
head -6 "$T/winter.csv" >"$T/winter5.csv"
"$TOOLS/mapmatch" --map "$T/tiny.h5" --query "$T/winter5.csv" -q >"$T/tiny_out" 2>"$T/tiny_err" ||
  { cat "$T/tiny_err" >&2; fail "mapmatch on the tiny map failed"; }
grep -q "allows a confidence of at most 0.000 for a full window of 10 queries" "$T/tiny_err" ||
  { cat "$T/tiny_err" >&2; fail "no warning for a map too short for its null sample"; }
"$M" --map "$T/tiny.h5" --query "$T/winter5.csv" -q >/dev/null 2>"$T/tiny_err_paper"
! grep -q "allows a confidence" "$T/tiny_err_paper" || fail "warning under the paper's rule"
# The stationary test (calibrated decision): a frame shown twice in a row (a walker who
# stops) is stationary the second time, not entered and not reported; --stationary-fraction 0
# turns the test off; a fraction outside [0, 1) is refused naming it.
{ head -21 "$T/winter.csv"; sed -n 21p "$T/winter.csv" | sed 's/^[^,]*,/standing_again,/'; } \
  >"$T/stand.csv"
for f in default 0; do
  extra=(); [[ $f == default ]] || extra=(--stationary-fraction "$f")
  "$TOOLS/mapmatch" --map "$T/summer.h5" --query "$T/stand.csv" --no-gnss -q "${extra[@]}" \
    --output "$T/stand_$f.jsonl" >/dev/null || fail "mapmatch --stationary-fraction $f"
  "$PY" - "$T/stand_$f.jsonl" "$f" <<'EOF' || fail "stationary flags ($f)"
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
assert len(rows) == 21 and [r["query_index"] for r in rows] == list(range(21)), len(rows)
flags = [r["stationary"] for r in rows]
if sys.argv[2] == "default":
    assert flags == [False] * 20 + [True], flags
    assert rows[20]["confidence"] == 0.0 and rows[20]["status"] != "matched", rows[20]
else:
    assert not any(flags), flags
EOF
done
expect_rc 1 "stationary_fraction = 1" -- "$TOOLS/mapmatch" --map "$T/summer.h5" \
  --query "$T/stand.csv" -q --stationary-fraction 1
echo "mapmatch tests passed"
