#!/usr/bin/env bash
# Compact storage of float channels (mapbuild/maptrim --storage): q8 and q4 maps built from real
# Gardens Point images are valid, shown by mapinfo, matched by mapmatch like the float32 map;
# maptrim converts (the same codes as a q8 build), trims and splits them, mapmerge joins pieces
# with the same quantisation and refuses different ones; bad requests and damaged parameters
# are errors naming the option or field.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
BIN=$1
need_dataset "$DATA/gardens_point"
T=$TMP

help_lists "$BIN/mapbuild" -- --storage q8 q4
help_lists "$BIN/maptrim" -- --storage
help_lists "$BIN/mapeval" matcher -- --storage

head -n 30 "$DATA/gardens_point/day_left.txt" | sed "s|^|$DATA/gardens_point/|" > "$T/db.txt"
head -n 30 "$DATA/gardens_point/day_right.txt" | sed "s|^|$DATA/gardens_point/|" > "$T/q.txt"
{
  echo "query,reference"
  for i in $(seq 0 29); do echo "$i,$i"; done
} > "$T/gt.csv"

build() {  # build OUT [mapbuild args...]
  local out=$1
  shift
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$out" --channels gist/color,ldb/color \
    --image-size 160x120 --threads 1 --quiet "$@"
}
build "$T/f32.h5"
build "$T/q8.h5" --storage q8
build "$T/q4.h5" --storage gist/color=q4

# Valid maps; mapinfo shows the storage and bytes per frame.
for m in f32 q8 q4; do "$BIN/mapinfo" "$T/$m.h5" --validate > /dev/null; done
"$BIN/mapinfo" "$T/q8.h5" > "$T/q8.txt"
grep -Eq "gist/color: l2, uint8 x [0-9]+, storage q8, 30 rows, .* \(([0-9.]+) bytes/frame\)" \
  "$T/q8.txt" || { cat "$T/q8.txt"; fail "mapinfo does not show the q8 storage"; }
grep -q "schema version: 1.6" "$T/q8.txt" || fail "mapinfo: schema version"
for m in f32 q8 q4; do "$BIN/mapinfo" "$T/$m.h5" --json > "$T/$m.json"; done
$PY - "$T/f32.json" "$T/q8.json" "$T/q4.json" <<'PY'
import json, sys
f32, q8, q4 = [{c["name"]: c for c in json.load(open(p))["channels"]} for p in sys.argv[1:]]
dim = f32["gist/color"]["dimension"]
assert f32["gist/color"]["storage"] == "float32" and f32["gist/color"]["bytes_per_frame"] == 4 * dim
assert q8["gist/color"]["storage"] == "q8" and q8["gist/color"]["element_type"] == "uint8"
assert q8["gist/color"]["dimension"] == dim
# Codes (dim bytes per row) plus one offset and one scale per dimension over 30 rows.
assert abs(q8["gist/color"]["bytes_per_frame"] - (dim + 8 * dim / 30)) < 1e-9, q8["gist/color"]
assert q4["gist/color"]["storage"] == "q4"
assert abs(q4["gist/color"]["bytes_per_frame"] - ((dim + 1) // 2 + 8 * dim / 30)) < 1e-9
for m in (f32, q8, q4):
    assert m["ldb/color"]["storage"] == "binary", m["ldb/color"]
PY
$PY - "$T/q8.h5" <<'PY'
import h5py, sys
with h5py.File(sys.argv[1], "r") as f:
    g = f["/channels/gist/color"]
    assert g.attrs["quantization"].decode() == "q8"
    assert g["data"].dtype == "uint8" and g["data"].shape[1] == g.attrs["dimension"]
    assert g["quant_scale"].shape == (g.attrs["dimension"],)
    assert "quantization" not in f["/channels/ldb/color"].attrs
PY

# mapmatch on the q8 map: recall@1 within 0.1 of the float32 map's on these 30 queries (the
# real-data accuracy figures are in docs/descriptors.md).
for m in f32 q8; do
  "$BIN/mapmatch" --map "$T/$m.h5" --query "$T/q.txt" --ground-truth "$T/gt.csv" --json -q \
    > "$T/$m.eval.json"
done
$PY - "$T/f32.eval.json" "$T/q8.eval.json" <<'PY'
import json, sys
a, b = [json.load(open(p)) for p in sys.argv[1:]]
assert a["num_queries"] == b["num_queries"] == 30
assert abs(a["recall_at_1"] - b["recall_at_1"]) <= 0.1, (a["recall_at_1"], b["recall_at_1"])
PY

# maptrim --storage q8 on the float32 map trains the same codes as mapbuild --storage q8.
"$BIN/maptrim" "$T/f32.h5" -o "$T/conv.h5" --storage q8 > /dev/null
for ds in data quant_offset quant_scale; do
  h5diff -q "$T/conv.h5" "$T/q8.h5" /channels/gist/color/$ds /channels/gist/color/$ds ||
    fail "maptrim --storage q8 and mapbuild --storage q8 differ in $ds"
done
"$BIN/maptrim" "$T/q8.h5" -o "$T/back.h5" --storage float32 > /dev/null
"$BIN/mapinfo" "$T/back.h5" --json | $PY -c '
import json, sys
c = {c["name"]: c for c in json.load(sys.stdin)["channels"]}
assert c["gist/color"]["storage"] == "float32", c["gist/color"]'

# Pieces of one q8 map keep its quantisation and merge back; separately trained ones do not.
"$BIN/maptrim" "$T/q8.h5" -o "$T/a.h5" --frames 0:15 > /dev/null
"$BIN/maptrim" "$T/q8.h5" -o "$T/b.h5" --frames 15:30 > /dev/null
"$BIN/mapmerge" "$T/a.h5" "$T/b.h5" -o "$T/ab.h5" > /dev/null
h5diff -q "$T/ab.h5" "$T/q8.h5" /channels/gist/color/data /channels/gist/color/data ||
  fail "merged q8 pieces differ from the whole map"
"$BIN/maptrim" "$T/f32.h5" -o "$T/b32.h5" --frames 15:30 --storage q8 > /dev/null
expect_fail 1 "quantisation parameters.*maptrim --storage" \
  "$BIN/mapmerge" "$T/a.h5" "$T/b32.h5" -o "$T/bad.h5"
[[ ! -e "$T/bad.h5" ]] || fail "a refused merge left an output"
# float32 against q8: the message says how to make them agree.
expect_fail 1 "storage 'q8' vs 'float32' \(give every input one storage first: maptrim --storage" \
  "$BIN/mapmerge" "$T/a.h5" "$T/f32.h5" -o "$T/bad.h5"

# Bad requests name the option and the channel.
expect_fail 1 "storage 'q9' is not float32, q8 or q4" build "$T/x.h5" --storage q9
expect_fail 1 "ldb/color is not an l2" build "$T/x.h5" --storage ldb/color=q8
expect_fail 1 "not with shards" build "$T/x.h5" --storage q8 --shard 1/2
expect_fail 1 "'gist/depth' is not a channel of the map" \
  "$BIN/maptrim" "$T/f32.h5" -o "$T/x.h5" --storage gist/depth=q8
[[ ! -e "$T/x.h5" ]] || fail "a refused build left an output"

# Damaged quantisation parameters: mapinfo --validate names the field.
cp "$T/q8.h5" "$T/nan.h5"
$PY - "$T/nan.h5" <<'PY'
import h5py, numpy, sys
with h5py.File(sys.argv[1], "r+") as f:
    s = f["/channels/gist/color/quant_scale"]
    v = s[...]
    v[4] = numpy.nan
    s[...] = v
PY
expect_fail 1 "quant_scale\[4\] = nan must be finite" "$BIN/mapinfo" "$T/nan.h5" --validate
expect_fail 1 "gist/color.*quant_offset/quant_scale\[4\] is not finite" \
  "$BIN/mapmatch" --map "$T/nan.h5" --query "$T/q.txt" -q
echo "storage test passed"
