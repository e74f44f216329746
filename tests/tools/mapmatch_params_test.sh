#!/usr/bin/env bash
# ctest cases for `mapmatch --params FILE` (a maptune parameter file): the file's values are
# used, explicit options override them, and a bad file is an error naming it.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
# These cases check the paper's decision rule (the calibrated default is tested by
# offroute_test.sh and the matcher unit tests).
printf '#!/bin/sh\nexec "%s" --decision paper "$@"\n' "$TOOLS/mapmatch" >"$TMP/mapmatch_paper"
chmod +x "$TMP/mapmatch_paper"
MAPMATCH="$TMP/mapmatch_paper"
MAPBUILD="$TOOLS/mapbuild"

"$MAPMATCH" --help >"$TMP/help.txt" && grep -q -- "--params" "$TMP/help.txt" || fail "--help lacks --params"
CORRIDOR="$DATA/corridor"
need_dataset "$CORRIDOR/ref.txt"
"$MAPBUILD" --traversal "$CORRIDOR/ref.txt" -o "$TMP/map.h5" --channels gist/color,ldb/color \
  --threads 2 -q
awk -v d="$CORRIDOR" 'NR<=30 {print d "/" $0}' "$CORRIDOR/query.txt" >"$TMP/q.txt"
awk -F, '/^#/ {next} $1<30' "$CORRIDOR/gt_vprbench_pm2.csv" >"$TMP/gt.csv"
cat >"$TMP/p.json" <<'JSON'
{"format": "mpr-matcher-params", "version": 1,
 "weights": {"gist/color": 1.0, "ldb/color": 0.0},
 "n_q": 1, "v_min": 0.4, "v_max": 2.5, "threshold": 0.999}
JSON
# With the file's n_q = 1 and ldb weight 0 a frame's score is 1 (gist votes for it) or 0, so the
# file's t = 0.999 reports every query; --n-q 10 on the command line overrides the file and
# scores fall below 1; --threshold 0 overrides the file's threshold too.
"$MAPMATCH" --map "$TMP/map.h5" --query "$TMP/q.txt" --ground-truth "$TMP/gt.csv" \
  --params "$TMP/p.json" --json -q >"$TMP/a.json"
"$MAPMATCH" --map "$TMP/map.h5" --query "$TMP/q.txt" --ground-truth "$TMP/gt.csv" \
  --params "$TMP/p.json" --n-q 10 --json -q >"$TMP/b.json"
"$MAPMATCH" --map "$TMP/map.h5" --query "$TMP/q.txt" --ground-truth "$TMP/gt.csv" \
  --params "$TMP/p.json" --n-q 10 --threshold 0 --json -q >"$TMP/c.json"
$PY - "$TMP/a.json" "$TMP/b.json" "$TMP/c.json" <<'PY' || fail "parameter file not honoured"
import json, sys
a, b, c = [json.load(open(f)) for f in sys.argv[1:]]
# a: n_q 1 from the file, every query has a gist vote of score 1 > 0.999.
assert a["matched"] == a["queries"] == 30, a
# b: --n-q 10 overrides the file; early queries (window not full) and disagreeing windows
# score below 0.999, so fewer are reported; the file's threshold still applies.
assert b["matched"] < 30, b
# c: --threshold 0 overrides the file's 0.999 as well: everything with votes is reported.
assert c["matched"] == 30, c
PY
printf '{"format": "mpr-matcher-params", "version": 1, "n_q": 0}' >"$TMP/bad.json"
set +e
"$MAPMATCH" --map "$TMP/map.h5" --query "$TMP/q.txt" --params "$TMP/bad.json" -q 2>"$TMP/err"
rc=$?
set -e
[[ $rc -eq 1 ]] || fail "bad parameter file: expected exit 1, got $rc"
grep -q "bad.json.*n_q" "$TMP/err" || { cat "$TMP/err"; fail "error does not name the file and field"; }
echo "mapmatch --params tests passed"
