#!/usr/bin/env bash
# mapindex, mapbuild --ann and the matcher's search paths: mapbuild --ann hnsw stores a graph
# of every dense channel (schema 1.2 /ann, mapinfo shows it, --validate checks it), mapmatch
# without GNSS reports search "ann" through it and "exact" with --search exact, with fixes
# "gated"; graphs over q8/q4 codes agree with the exhaustive compact search; mapindex adds
# graphs to a map without them (also one marked schema 1.1) and --remove drops them; merged
# maps and trims that change the frames carry none, a trim that keeps every frame keeps the
# graphs of unchanged rows and the null sample; bad input fails naming the file.
#   $1 tools dir
source "$(dirname "$0")/lib.sh"
BIN="$1"
T=$TMP
"$BIN/mapindex" --help >"$TMP/help.txt" && grep -q "ungated-search graphs" "$TMP/help.txt" || fail "--help"
"$BIN/mapbuild" --help >"$TMP/help_build.txt"
grep -q -- "--ann " "$TMP/help_build.txt" || fail "mapbuild --help lacks --ann"
"$BIN/mapmatch" --help >"$TMP/help_match.txt"
grep -q -- "--search" "$TMP/help_match.txt" || fail "mapmatch --help lacks --search"
import_example "$BIN" "$T"
build() { build_example "$BIN" "$T" "$@"; }
build -o "$T/ann.h5" --ann hnsw --ann-m 8
build -o "$T/plain.h5"
graphs() { "$BIN/mapinfo" "$1" --json | $PY -c "import json,sys; print(','.join(a['channel'] for a in json.load(sys.stdin)['ann']))"; }
[[ $(graphs "$T/ann.h5") == "gist/color,ldb/color" ]] || fail "mapbuild --ann stored: $(graphs "$T/ann.h5")"
[[ -z $(graphs "$T/plain.h5") ]] || fail "a map built without --ann has graphs"
"$BIN/mapinfo" "$T/ann.h5" | grep -q "ann index:      ldb/color: hnsw m=8" || fail "mapinfo text lacks the graph"
"$BIN/mapinfo" "$T/plain.h5" | grep -q "ann index:      none" || fail "mapinfo text lacks 'none'"
"$BIN/mapinfo" "$T/ann.h5" --validate >/dev/null || fail "the indexed map does not validate"

# Paths: ungated through the graph, exhaustive on request, gated with fixes.
paths() { $PY -c "import json,sys; print(' '.join(sorted({json.loads(l)['search'] for l in open(sys.argv[1])})))" "$1"; }
"$BIN/mapmatch" --map "$T/ann.h5" --query "$T/winter.csv" --no-gnss --search ann -q \
  --output "$T/ann.jsonl" >/dev/null
"$BIN/mapmatch" --map "$T/ann.h5" --query "$T/winter.csv" --no-gnss --search exact -q \
  --output "$T/exact.jsonl" >/dev/null
"$BIN/mapmatch" --map "$T/ann.h5" --query "$T/winter.csv" --search ann -q \
  --output "$T/gated.jsonl" >/dev/null
"$BIN/mapmatch" --map "$T/ann.h5" --query "$T/winter.csv" --no-gnss -q \
  --output "$T/auto.jsonl" >/dev/null
[[ $(paths "$T/ann.jsonl") == "ann" ]] || fail "--search ann: $(paths "$T/ann.jsonl")"
[[ $(paths "$T/exact.jsonl") == "exact" ]] || fail "--search exact: $(paths "$T/exact.jsonl")"
# With fixes: gated (exact) wherever the query has one, through the graph where it has none.
$PY - "$T/gated.jsonl" <<'PY' || fail "with fixes: wrong paths"
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
assert all(r["search"] == ("gated" if r["has_fix"] else "ann") for r in rows)
assert sum(r["has_fix"] for r in rows) > 200
PY
[[ $(paths "$T/auto.jsonl") == "exact" ]] || fail "auto on a small map: $(paths "$T/auto.jsonl")"
"$BIN/mapmatch" --map "$T/ann.h5" --query "$T/winter.csv" --no-gnss --ann-min-frames 10 -q \
  --output "$T/auto_low.jsonl" >/dev/null
[[ $(paths "$T/auto_low.jsonl") == "ann" ]] || fail "auto above --ann-min-frames: $(paths "$T/auto_low.jsonl")"
$PY - "$T/ann.jsonl" "$T/exact.jsonl" <<'PY'
import json, sys
a = [json.loads(l) for l in open(sys.argv[1])]
b = [json.loads(l) for l in open(sys.argv[2])]
assert len(a) == len(b) == 240, (len(a), len(b))
same = sum(x["channels"][c]["frame"] == y["channels"][c]["frame"] for x, y in zip(a, b) for c in range(2))
assert same >= 0.99 * 2 * len(a), same
PY
expect_fail 1 "has no ungated-search index" "$BIN/mapmatch" --map "$T/plain.h5" \
  --query "$T/winter.csv" --no-gnss --search ann -q
expect_fail 1 "search" "$BIN/mapmatch" --map "$T/plain.h5" --query "$T/winter.csv" --search fast -q

# mapindex: adds graphs (here to a map marked schema 1.1), --channels, --remove.
cp "$T/plain.h5" "$T/old.h5"
$PY - "$T/old.h5" <<'PY'
import h5py, sys, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    f.attrs["schema_version_minor"] = np.int32(1)
PY
"$BIN/mapindex" "$T/old.h5" --json --threads 1 >"$T/index.json"
$PY -c "import json; d=json.load(open('$T/index.json')); assert d['schema_before']=='1.1' and [c['channel'] for c in d['indexed']]==['gist/color','ldb/color'], d"
[[ $(graphs "$T/old.h5") == "gist/color,ldb/color" ]] || fail "mapindex stored: $(graphs "$T/old.h5")"
"$BIN/mapinfo" "$T/old.h5" --validate >/dev/null || fail "mapindex output does not validate"
"$BIN/mapindex" "$T/plain.h5" -o "$T/ldb_only.h5" --channels ldb/color >/dev/null
[[ $(graphs "$T/ldb_only.h5") == "ldb/color" ]] || fail "--channels: $(graphs "$T/ldb_only.h5")"
[[ -z $(graphs "$T/plain.h5") ]] || fail "mapindex -o changed its input"
"$BIN/mapindex" "$T/ldb_only.h5" --remove >/dev/null
[[ -z $(graphs "$T/ldb_only.h5") ]] || fail "--remove kept a graph"

# Compact storage: graphs over q4 / q8 codes (mapbuild --storage with --ann, mapindex on a map
# converted by maptrim --storage), searched and re-ranked on the codes: mapmatch's ungated
# matches through them equal the exhaustive compact search's for >= 99% of the queries; a
# damaged stored graph of a coded channel is refused naming the field.
build -o "$T/q4ann.h5" --storage gist/color=q4 --ann hnsw --ann-m 8
[[ $(graphs "$T/q4ann.h5") == "gist/color,ldb/color" ]] || fail "q4 map graphs: $(graphs "$T/q4ann.h5")"
"$BIN/mapinfo" "$T/q4ann.h5" --validate >/dev/null || fail "the q4 map with graphs does not validate"
"$BIN/mapinfo" "$T/q4ann.h5" --json | $PY -c '
import json, sys
c = {c["name"]: c for c in json.load(sys.stdin)["channels"]}
assert c["gist/color"]["storage"] == "q4", c["gist/color"]' || fail "the q4 map is not q4"
"$BIN/mapmatch" --map "$T/q4ann.h5" --query "$T/winter.csv" --no-gnss --search ann -q \
  --output "$T/q4ann.jsonl" >/dev/null
"$BIN/mapmatch" --map "$T/q4ann.h5" --query "$T/winter.csv" --no-gnss --search exact -q \
  --output "$T/q4exact.jsonl" >/dev/null
[[ $(paths "$T/q4ann.jsonl") == "ann" ]] || fail "q4 --search ann: $(paths "$T/q4ann.jsonl")"
$PY - "$T/q4ann.jsonl" "$T/q4exact.jsonl" <<'PY'
import json, sys
a = [json.loads(l) for l in open(sys.argv[1])]
b = [json.loads(l) for l in open(sys.argv[2])]
assert len(a) == len(b) == 240, (len(a), len(b))
for c in range(2):
    same = sum(x["channels"][c]["frame"] == y["channels"][c]["frame"] for x, y in zip(a, b))
    assert same >= 0.99 * len(a), (c, same)
PY
[[ $? -eq 0 ]] || fail "q4 graph matches differ from the exhaustive compact search"
"$BIN/maptrim" "$T/plain.h5" -o "$T/q8.h5" --storage q8 >/dev/null
"$BIN/mapindex" "$T/q8.h5" --threads 1 >/dev/null
[[ $(graphs "$T/q8.h5") == "gist/color,ldb/color" ]] || fail "mapindex on q8: $(graphs "$T/q8.h5")"
"$BIN/mapinfo" "$T/q8.h5" --validate >/dev/null || fail "mapindex's q8 output does not validate"
cp "$T/q4ann.h5" "$T/q4bad.h5"
$PY - "$T/q4bad.h5" <<'PY'
import h5py, sys
with h5py.File(sys.argv[1], "r+") as f:
    n = f["/ann/gist/color/neighbors"]
    n[5] = 999999
PY
expect_fail 1 "neighbors.5. = 999999" "$BIN/mapinfo" "$T/q4bad.h5" --validate
expect_fail 1 "neighbors.5. = 999999" "$BIN/mapmatch" --map "$T/q4bad.h5" \
  --query "$T/winter.csv" --no-gnss -q

# A trimmed map carries no graphs (nor a null sample), and maptrim says so.
"$BIN/maptrim" "$T/ann.h5" -o "$T/trim.h5" --frames 0:120 >"$T/trim.out"
[[ -z $(graphs "$T/trim.h5") ]] || fail "a trimmed map kept its graphs"
grep -q "dropped:   the ungated-search graphs of .*(mapindex adds them again)" "$T/trim.out" ||
  { cat "$T/trim.out"; fail "maptrim did not say it dropped the graphs"; }
"$BIN/mapmerge" "$T/ann.h5" "$T/old.h5" -o "$T/merged.h5" --prefix-ids >/dev/null
[[ -z $(graphs "$T/merged.h5") ]] || fail "a merged map kept graphs"

# A trim that keeps every frame and a channel's rows keeps what was computed from them: the
# map fit to ship (--drop-sources) carries the graphs and the null sample bit for bit, and
# matches exactly as the map it came from; a dropped channel takes its graph and its part of
# the sample along; other storage for one channel drops its graph and the sample (drawn from
# its rows), not the other channel's graph.
"$BIN/maptrim" "$T/ann.h5" -o "$T/ship.h5" --drop-sources >"$T/ship.out"
[[ $(graphs "$T/ship.h5") == "gist/color,ldb/color" ]] || fail "--drop-sources dropped graphs"
grep -q "kept:      the null sample and the ungated-search graphs of gist/color, ldb/color (every frame and those rows unchanged)" \
  "$T/ship.out" || { cat "$T/ship.out"; fail "maptrim did not say what it kept"; }
! grep -q "dropped:   the" "$T/ship.out" || { cat "$T/ship.out"; fail "maptrim said it dropped derived parts"; }
# derived A B [CHANNEL...]: /ann and /calibration of B equal A's (only CHANNELs' parts when
# given), every dataset and attribute.
derived() {
  $PY - "$@" <<'PY'
import sys
import h5py
import numpy as np
a_path, b_path, only = sys.argv[1], sys.argv[2], sys.argv[3:]
def items(f, root):
    out = {}
    def visit(name, obj):
        if only and name.startswith("channels/") and name.count("/") >= 2 and \
                "/".join(name.split("/")[1:3]) not in only:
            return
        if only and root == "ann" and name.count("/") >= 1 and "/".join(name.split("/")[:2]) not in only:
            return
        out[name] = obj[()] if isinstance(obj, h5py.Dataset) else None
        for k, v in obj.attrs.items():
            if not (root == "calibration" and name == "channels" and k == "count"):
                out[name + "@" + k] = v
    g = f[root]
    for k, v in g.attrs.items():
        if not (root == "ann" and k == "count"):
            out["@" + k] = v
    g.visititems(visit)
    return out
with h5py.File(a_path, "r") as fa, h5py.File(b_path, "r") as fb:
    for root in ("ann", "calibration"):
        assert (root in fa) == (root in fb), root
        if root not in fb:
            continue
        x, y = items(fa, root), items(fb, root)
        assert set(y) <= set(x), (root, sorted(set(y) - set(x)))
        for k in y:
            assert np.array_equal(np.asarray(x[k]), np.asarray(y[k])), (root, k)
        if not only:
            assert set(x) == set(y), (root, sorted(set(x) - set(y)))
PY
}
derived "$T/ann.h5" "$T/ship.h5" || fail "--drop-sources changed the graphs or the null sample"
decisions() {
  $PY -c "
import json, sys
for l in open(sys.argv[1]):
    r = json.loads(l)
    print(r['status'], r['best_frame'], r['confidence'], r['search'], [c['frame'] for c in r['channels']])
" "$1"
}
for m in ann ship; do
  "$BIN/mapmatch" --map "$T/$m.h5" --query "$T/winter.csv" --no-gnss --search ann -q \
    --output "$T/$m.cmp.jsonl" >/dev/null 2>&1
done
[[ "$(decisions "$T/ann.cmp.jsonl")" == "$(decisions "$T/ship.cmp.jsonl")" ]] ||
  fail "the shipped map matches otherwise than the map it came from"
$PY -c "import json,sys; assert any(json.loads(l)['search'] == 'ann' for l in open(sys.argv[1]))" \
  "$T/ship.cmp.jsonl" || fail "the shipped map's queries did not use its graphs"
# The kept sample is the one mapcalibrate draws for the trimmed map.
"$BIN/mapcalibrate" "$T/ship.h5" -o "$T/ship_cal.h5" >/dev/null
$PY - "$T/ship.h5" "$T/ship_cal.h5" <<'PY' || fail "the kept sample is not the one mapcalibrate draws"
import sys
import h5py
import numpy as np
with h5py.File(sys.argv[1], "r") as a, h5py.File(sys.argv[2], "r") as b:
    names = []
    a["calibration"].visit(names.append)
    for n in names:
        if isinstance(a["calibration"][n], h5py.Dataset):
            assert np.array_equal(a["calibration"][n][()], b["calibration"][n][()]), n
    assert dict(a["calibration"].attrs) == dict(b["calibration"].attrs)
PY
"$BIN/maptrim" "$T/ann.h5" -o "$T/gist.h5" --drop-channels ldb/color --json >"$T/gist.json"
[[ $(graphs "$T/gist.h5") == "gist/color" ]] || fail "--drop-channels: $(graphs "$T/gist.h5")"
$PY -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['ann_kept'] == ['gist/color'] and j['ann_dropped'] == [] and j['calibration_kept'] and not j['calibration_dropped'], j" \
  "$T/gist.json" || fail "--drop-channels --json: kept and dropped parts"
derived "$T/ann.h5" "$T/gist.h5" gist/color || fail "--drop-channels changed the kept channel's parts"
"$BIN/mapinfo" "$T/gist.h5" --validate >/dev/null || fail "the channel-dropped map does not validate"
"$BIN/maptrim" "$T/ann.h5" -o "$T/gq8.h5" --storage gist/color=q8 --json >"$T/gq8.json"
[[ $(graphs "$T/gq8.h5") == "ldb/color" ]] || fail "--storage gist/color=q8: $(graphs "$T/gq8.h5")"
$PY -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['ann_kept'] == ['ldb/color'] and j['ann_dropped'] == ['gist/color'] and not j['calibration_kept'] and j['calibration_dropped'], j" \
  "$T/gq8.json" || fail "--storage --json: kept and dropped parts"

# A graph is bound to the rows it was built over (schema 1.6 row digests): one grafted from
# another map of as many frames (other rows: the winter traversal) is refused by every reader,
# naming the channel and the way out; mapindex rebuilds it (and --remove drops it) without
# reading it. A graph without a digest (written before 1.6) reads as before, and mapinfo says
# it is not bound.
"$BIN/mapbuild" --traversal "$T/winter.csv" --channels gist/color,ldb/color --image-size 64x32 \
  --gist-internal-width 64 --gist-internal-height 32 --gnss-radius-m 500 --quiet \
  -o "$T/other.h5" --ann hnsw --ann-m 8
$PY - "$T/ann.h5" "$T/other.h5" "$T/graft.h5" "$T/unbound.h5" <<'PY' || fail "grafting a graph"
import shutil, sys
import h5py
mine, other, graft, unbound = sys.argv[1:]
shutil.copy(mine, graft)
shutil.copy(mine, unbound)
with h5py.File(graft, "r+") as f, h5py.File(other, "r") as o:
    assert f["ann/gist/color"].attrs["rows_sha256"] == f["channels/gist/color"].attrs["rows_sha256"]
    assert o["channels/gist/color"].attrs["rows_sha256"] != f["channels/gist/color"].attrs["rows_sha256"]
    del f["ann/gist/color"]
    o.copy(o["ann/gist/color"], f["ann/gist"], "color")
with h5py.File(unbound, "r+") as f:
    for c in ("gist/color", "ldb/color"):
        del f["ann/" + c].attrs["rows_sha256"]
PY
for tool in "$BIN/mapinfo $T/graft.h5" "$BIN/mapmatch --map $T/graft.h5 --query $T/winter.csv -q"; do
  expect_fail 1 "graft.h5.*ann 'gist/color': built over other rows .* mapindex MAP --channels gist/color builds it again" $tool
done
"$BIN/mapindex" "$T/graft.h5" -o "$T/mended.h5" --threads 1 >/dev/null || fail "mapindex did not mend a grafted graph"
"$BIN/mapinfo" "$T/mended.h5" --validate >/dev/null || fail "the mended map does not validate"
# The grafted channel alone, the other graph kept as it was.
"$BIN/mapindex" "$T/graft.h5" -o "$T/mended_gist.h5" --channels gist/color --threads 1 >/dev/null ||
  fail "mapindex --channels did not mend the grafted graph"
"$BIN/mapinfo" "$T/mended_gist.h5" --validate >/dev/null || fail "the channel-mended map does not validate"
$PY -c "
import h5py, sys, numpy as np
with h5py.File(sys.argv[1], 'r') as a, h5py.File(sys.argv[2], 'r') as b:
    assert np.array_equal(a['ann/ldb/color/neighbors'][()], b['ann/ldb/color/neighbors'][()])
    assert b['ann/gist/color'].attrs['rows_sha256'] == b['channels/gist/color'].attrs['rows_sha256']
" "$T/ann.h5" "$T/mended_gist.h5" || fail "mapindex --channels: the other graph changed or the rebuilt one is unbound"
"$BIN/mapindex" "$T/graft.h5" -o "$T/cleared.h5" --remove >"$T/cleared.out" || fail "mapindex --remove on a grafted graph"
grep -q "2 graph(s) removed" "$T/cleared.out" || { cat "$T/cleared.out"; fail "--remove count"; }
[[ -z $(graphs "$T/cleared.h5") ]] || fail "--remove left graphs"
# Rows changed in the file behind the digests' back: mapinfo --validate recomputes them.
cp "$T/ann.h5" "$T/edited.h5"
$PY -c "
import h5py, sys
with h5py.File(sys.argv[1], 'r+') as f: f['channels/gist/color/data'][7, 3] += 0.5
" "$T/edited.h5"
"$BIN/mapinfo" "$T/edited.h5" >/dev/null || fail "mapinfo without --validate read the edited map"
expect_fail 1 "edited.h5: channel 'gist/color': rows_sha256 .* does not match its rows" \
  "$BIN/mapinfo" "$T/edited.h5" --validate
# Rewriting it keeps the graph built over the old rows: refused, naming the way out; mapindex
# indexes the rows as they are now and records their digest afresh.
expect_fail 1 "ann 'gist/color': the graph was built over other rows than the channel holds now .*mapindex MAP builds it again" \
  "$BIN/mapcalibrate" "$T/edited.h5" -o "$T/edited_cal.h5"
"$BIN/mapindex" "$T/edited.h5" -o "$T/edited_idx.h5" --threads 1 >/dev/null || fail "mapindex did not mend edited rows"
"$BIN/mapinfo" "$T/edited_idx.h5" --validate >/dev/null || fail "the re-indexed edited map does not validate"
"$BIN/mapinfo" "$T/unbound.h5" | grep -q "ann index:      gist/color: .*not bound to the rows (built before schema 1.6" ||
  fail "mapinfo does not say a graph is unbound"
"$BIN/mapinfo" "$T/ann.h5" --json | $PY -c "import json,sys; assert all(a['bound_to_rows'] for a in json.load(sys.stdin)['ann'])" ||
  fail "mapinfo --json: bound graphs"
"$BIN/mapmatch" --map "$T/unbound.h5" --query "$T/winter.csv" --no-gnss --search ann -q \
  --output "$T/unbound.cmp.jsonl" >/dev/null 2>&1 || fail "an unbound graph is not read as before"
[[ "$(decisions "$T/ann.cmp.jsonl")" == "$(decisions "$T/unbound.cmp.jsonl")" ]] ||
  fail "an unbound graph matches otherwise"

# Bad input.
expect_fail 1 "nothere.h5" "$BIN/mapindex" "$T/nothere.h5"
echo "not a map" >"$T/bad.h5"
expect_fail 1 "bad.h5" "$BIN/mapindex" "$T/bad.h5"
expect_fail 1 "m = 1" "$BIN/mapindex" "$T/plain.h5" --m 1
expect_fail 1 "no channel 'gist/depth'" "$BIN/mapindex" "$T/plain.h5" --channels gist/depth
expect_fail 1 "expected hnsw or none" build -o "$T/x.h5" --ann ivf
[[ ! -e "$T/nothere.h5" && ! -e "$T/x.h5" ]] || fail "a failed run left a file"
echo "mapindex tests passed"
