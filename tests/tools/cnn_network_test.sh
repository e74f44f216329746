#!/usr/bin/env bash
# The cnn/color channel end to end on the bundled example route (no datasets needed): the
# shipped network is the default, a user's --cnn-model travels inside the map, is refused when
# not trusted (message naming channel and hash), accepted with --trust-network SHA256|FILE
# after the file is gone, and kept by maptrim/mapmerge.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
BIN=$1
T=$TMP
EX="$MPR_SOURCE_DIR/examples/nordland"
head -n 40 "$EX/summer.txt" | sed "s|^|$EX/|" > "$T/db.txt"
head -n 40 "$EX/winter.txt" | sed "s|^|$EX/|" > "$T/q.txt"
$PY -c "print('query_index,db_index'); [print(f'{i},{i}') for i in range(40)]" > "$T/gt.csv"

"$BIN/mapbuild" --help >"$TMP/help.txt" && grep -q -- "--cnn-options" "$TMP/help.txt" || fail "mapbuild help lacks --cnn-options"
"$BIN/mapmatch" --help >"$TMP/help.txt" && grep -q -- "--trust-network" "$TMP/help.txt" || fail "mapmatch help lacks --trust-network"

# 1. No --cnn-model: the shipped network, named by hash, nothing embedded.
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/shipped.h5" --channels gist/color,cnn/color \
  --image-size 128x64 --threads 1 --quiet
"$BIN/mapinfo" "$T/shipped.h5" --validate > /dev/null
"$BIN/mapinfo" "$T/shipped.h5" --json > "$T/shipped.json"
$PY - "$T/shipped.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
c = {c["name"]: c for c in j["channels"]}["cnn/color"]
p = c["params"]
assert p["model_path"] == "builtin:mobilenet_v1_0.5_trunk", p
assert len(p["model_sha256"]) == 64, p
assert p["input_layout"] == "nhwc" and p["swap_rb"] and p["pooling"] == "gem" and p["l2_normalize"], p
assert j["networks"] == [], j["networks"]
PY
"$BIN/mapmatch" --map "$T/shipped.h5" --query "$T/q.txt" --ground-truth "$T/gt.csv" --json -q \
  > "$T/shipped_eval.json"
$PY -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['queries'] == 40, j" \
  "$T/shipped_eval.json"

# 2. A user's model (a tiny real ONNX network) is stored in the map.
$PY "$MPR_SOURCE_DIR/tests/match/cnn/make_tiny_cnn.py" "$T/tiny.onnx" 5 || exit 77
SHA=$(sha256sum "$T/tiny.onnx" | cut -d' ' -f1)
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/user.h5" --channels gist/color,cnn/color \
  --image-size 128x64 --threads 1 --quiet --cnn-model "$T/tiny.onnx" --cnn-layers pool \
  --cnn-options '{"input_width":64,"input_height":48,"scale":0.0039,"mean":[0,0,0],"l2_normalize":true}'
"$BIN/mapinfo" "$T/user.h5" | grep -q "network: *tiny.onnx, 2[0-9]* bytes, SHA-256 $SHA" ||
  fail "mapinfo does not show the embedded network"
"$BIN/mapinfo" "$T/user.h5" --json > "$T/user.json"
$PY - "$T/user.json" "$SHA" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert [n["sha256"] for n in j["networks"]] == [sys.argv[2]], j["networks"]
assert j["networks"][0]["file_name"] == "tiny.onnx"
PY
cp "$T/tiny.onnx" "$T/copy.onnx"
rm "$T/tiny.onnx"

# 3. Not trusted: refused, naming the channel and the hash.
expect_fail 1 "channel cnn/color.*$SHA.*not on this device's allow-list.*--trust-network" \
  "$BIN/mapmatch" --map "$T/user.h5" --query "$T/q.txt" -q
expect_fail 1 "--trust-network 'nope' is neither a 64-digit SHA-256 nor a file" \
  "$BIN/mapmatch" --map "$T/user.h5" --query "$T/q.txt" -q --trust-network nope
# 4. Trusted by hash or by a copy of the file: matches from the map alone (the file is gone).
"$BIN/mapmatch" --map "$T/user.h5" --query "$T/q.txt" --ground-truth "$T/gt.csv" --json -q \
  --trust-network "$SHA" > "$T/by_sha.json"
"$BIN/mapmatch" --map "$T/user.h5" --query "$T/q.txt" --ground-truth "$T/gt.csv" --json -q \
  --trust-network "$T/copy.onnx" > "$T/by_file.json"
cmp -s <($PY -c "import json,sys; j=json.load(open(sys.argv[1])); j.pop('seconds', None); print(json.dumps(j.get('recall_at_1')))" "$T/by_sha.json") \
       <($PY -c "import json,sys; j=json.load(open(sys.argv[1])); j.pop('seconds', None); print(json.dumps(j.get('recall_at_1')))" "$T/by_file.json") ||
  fail "trusting by hash and by file disagree"

# 5. maptrim keeps the network with the channel and drops it with the channel; mapmerge keeps one.
"$BIN/maptrim" "$T/user.h5" -o "$T/trim_keep.h5" --frames 0:20 > /dev/null
"$BIN/maptrim" "$T/user.h5" -o "$T/trim_drop.h5" --drop-channels cnn/color > /dev/null
"$BIN/maptrim" "$T/user.h5" -o "$T/trim_rest.h5" --frames 20: > /dev/null
"$BIN/mapmerge" "$T/trim_keep.h5" "$T/trim_rest.h5" -o "$T/merged.h5" > /dev/null
for m in trim_keep trim_drop merged; do "$BIN/mapinfo" "$T/$m.h5" --json > "$T/$m.json"; done
$PY - "$T" "$SHA" <<'PY'
import json, sys
t, sha = sys.argv[1], sys.argv[2]
n = lambda m: [x["sha256"] for x in json.load(open(f"{t}/{m}.json"))["networks"]]
assert n("trim_keep") == [sha], n("trim_keep")
assert n("trim_drop") == [], n("trim_drop")
assert n("merged") == [sha], n("merged")
PY
"$BIN/mapmatch" --map "$T/merged.h5" --query "$T/q.txt" -q --trust-network "$SHA" > /dev/null
echo "cnn network test passed"
