#!/usr/bin/env bash
# Maps fit to ship: maptrim --drop-sources (no survey-machine paths, hashes kept), mapinfo's
# report of what a map carries, and Ed25519 signatures (mapsign; --sign-key of maptrim and
# mapmerge), checked by mapmatch --trusted-keys and the Python module before HDF5 opens the
# file: a good map, a tampered byte, a wrong key, an unsigned map, a tampered signature, signed
# trimmed and merged maps, a stale signature; a file that is not a map or a damaged map is not
# signed. $1 = tools dir, $2 = make_match_test_map.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
MAKE_MAP=$2
BUILD=$(cd "$TOOLS/.." && pwd)
EX="${MPR_SOURCE_DIR:?}/examples/nordland"
T=$TMP
S="$TOOLS/mapsign"
info() { "$TOOLS/mapinfo" --json "$1" | "$PY" -c "import json,sys; j=json.load(sys.stdin); print($2)"; }

"$S" --help >"$TMP/help.txt" && grep -q -- "--trusted-keys" "$TMP/help.txt" || fail "--help"
"$TOOLS/maptrim" --help >"$TMP/help.txt" && grep -q -- "--drop-sources" "$TMP/help.txt" || fail "maptrim --help"
openssl genpkey -algorithm ed25519 -out "$T/a.pem" 2>/dev/null
openssl pkey -in "$T/a.pem" -pubout -out "$T/a.pub.pem"
openssl genpkey -algorithm ed25519 -out "$T/b.pem" 2>/dev/null
openssl pkey -in "$T/b.pem" -pubout -out "$T/b.pub.pem"
cat "$T/b.pub.pem" "$T/a.pub.pem" >"$T/both.pub.pem"

"$MAKE_MAP" "$T/m.h5" "$EX/summer.txt" "$EX/gps_summer.csv" 64 32 500 gist/color ldb/color
{ echo "frame_id,color"; for i in 10 11 12; do echo "w$i,$EX/$(sed -n "$((i + 1))p" "$EX/winter.txt")"; done; } >"$T/q.csv"
match() { "$TOOLS/mapmatch" --map "$1" --query "$T/q.csv" -q "${@:2}"; }

# Unsigned and no trusted set: matched as before; mapinfo says it is unsigned.
match "$T/m.h5" >/dev/null
"$TOOLS/mapinfo" "$T/m.h5" | grep -q "^signature: *none" || fail "mapinfo: unsigned"
[ "$(info "$T/m.h5" 'j["signature"]')" = None ] || fail "mapinfo --json: unsigned"
# A trusted set is configured: the unsigned map is refused.
expect_fail 1 "m.h5: unsigned map \(no .*m.h5.sig\) refused" match "$T/m.h5" --trusted-keys "$T/a.pub.pem"

# Only a valid map is signed: a file that is not a map, and a map with a damaged dataset, get
# no signature (a device trusts what carries one).
echo "not a map" >"$T/text.h5"
expect_fail 1 "text.h5: not signed \(nor any other map given\): .*text.h5: not an HDF5 file" \
  "$S" --key "$T/a.pem" "$T/m.h5" "$T/text.h5"
[ ! -e "$T/text.h5.sig" ] || fail "a file that is not a map was signed"
[ ! -e "$T/m.h5.sig" ] || fail "a valid map was signed although another map given was refused"
cp "$T/m.h5" "$T/damaged.h5"
"$PY" - "$T/damaged.h5" <<'EOF'
import h5py, sys
with h5py.File(sys.argv[1], "r") as f:  # a byte of the first descriptor chunk, on disk
    offset = f["/channels/gist/color/data"].id.get_chunk_info(0).byte_offset
with open(sys.argv[1], "r+b") as f:
    f.seek(offset + 5)
    b = f.read(1)
    f.seek(offset + 5)
    f.write(bytes([b[0] ^ 0xFF]))
EOF
expect_fail 1 "damaged.h5: not signed .*checksum" "$S" --key "$T/a.pem" "$T/damaged.h5"
[ ! -e "$T/damaged.h5.sig" ] || fail "a damaged map was signed"

# Signed: accepted by the key (alone or in a set of two), by mapsign --verify and mapinfo.
"$S" --key "$T/a.pem" "$T/m.h5" | grep -q "signed by key" || fail "mapsign output"
match "$T/m.h5" --trusted-keys "$T/a.pub.pem" >/dev/null
match "$T/m.h5" --trusted-keys "$T/b.pub.pem,$T/a.pub.pem" >/dev/null
match "$T/m.h5" --trusted-keys "$T/both.pub.pem" >/dev/null
"$S" --verify --trusted-keys "$T/a.pub.pem" "$T/m.h5" | grep -q "signature valid" || fail verify
[ "$(info "$T/m.h5" 'j["signature"]["valid"]')" = True ] || fail "mapinfo: valid"
"$TOOLS/mapinfo" --validate "$T/m.h5" | grep -q "^validation: *ok" || fail "mapinfo --validate: signed"
KEY_A=$(info "$T/m.h5" 'j["signature"]["key_id"]')
[[ $KEY_A =~ ^[0-9a-f]{16}$ ]] || fail "key id $KEY_A"

# Wrong key.
expect_fail 1 "m.h5: signed by key $KEY_A, which is not in the trusted key set" \
  match "$T/m.h5" --trusted-keys "$T/b.pub.pem"
expect_fail 1 "not in the trusted key set" "$S" --verify --trusted-keys "$T/b.pub.pem" "$T/m.h5"

# A tampered byte: the first byte of the HDF5 signature itself. The refusal is the signature
# check's (HDF5 would have said "not an HDF5 file"): the file never reached the HDF5 parser.
cp "$T/m.h5" "$T/t.h5"; cp "$T/m.h5.sig" "$T/t.h5.sig"
"$PY" - "$T/t.h5" 0 <<'PYEOF'
import sys
p, off = sys.argv[1], int(sys.argv[2])
b = bytearray(open(p, "rb").read()); b[off] ^= 0x01; open(p, "wb").write(b)
PYEOF
expect_fail 1 "t.h5: content differs from what was signed \(SHA-256 " \
  match "$T/t.h5" --trusted-keys "$T/a.pub.pem"
! grep -q "HDF5" "$TMP/err" || fail "HDF5 saw the tampered file"
# ...and a byte in the middle (a descriptor row).
cp "$T/m.h5" "$T/t.h5"
"$PY" - "$T/t.h5" "$(($(stat -c %s "$T/m.h5") / 2))" <<'PYEOF'
import sys
p, off = sys.argv[1], int(sys.argv[2])
b = bytearray(open(p, "rb").read()); b[off] ^= 0x80; open(p, "wb").write(b)
PYEOF
expect_fail 1 "content differs from what was signed" match "$T/t.h5" --trusted-keys "$T/a.pub.pem"
# A tampered signature (one hex digit of the Ed25519 signature changed).
cp "$T/m.h5" "$T/t.h5"
"$PY" - "$T/m.h5.sig" "$T/t.h5.sig" <<'PYEOF'
import sys
lines = open(sys.argv[1]).read().splitlines()
out = []
for l in lines:
    if l.startswith("signature "):
        h = l.split()[1]
        l = "signature " + ("0" if h[0] != "0" else "1") + h[1:]
    out.append(l)
open(sys.argv[2], "w").write("\n".join(out) + "\n")
PYEOF
expect_fail 1 "t.h5: the Ed25519 signature in .*t.h5.sig does not verify with key $KEY_A" \
  match "$T/t.h5" --trusted-keys "$T/a.pub.pem"
[ "$(info "$T/t.h5" 'j["signature"]["valid"]')" = False ] || fail "mapinfo: invalid signature"
# --validate fails on it (every reader with a trusted key set would refuse the map), and
# --json says why.
expect_fail 1 "signature: .*t.h5: the Ed25519 signature in .*t.h5.sig does not verify" \
  "$TOOLS/mapinfo" --validate "$T/t.h5"
"$TOOLS/mapinfo" --validate --json "$T/t.h5" >"$TMP/j" 2>/dev/null && fail "mapinfo --validate --json: exit 0"
"$PY" -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["valid"] is False and "does not verify" in j["validation_error"], j["validation_error"]' "$TMP/j" || fail "mapinfo --validate --json: signature"
# A signature of other bytes (a map rebuilt or edited after signing, with the old .sig copied
# beside it).
"$TOOLS/maptrim" "$T/m.h5" -o "$T/o.h5" --frames 0:120 >/dev/null
cp "$T/m.h5.sig" "$T/o.h5.sig"
expect_fail 1 "signature: .*o.h5: content differs from what was signed" \
  "$TOOLS/mapinfo" --validate "$T/o.h5"
echo "garbage" >"$T/t.h5.sig"
expect_fail 1 "signature: .*t.h5.sig:1: expected 'mpr-map-signature 1'" "$TOOLS/mapinfo" --validate "$T/t.h5"
expect_fail 1 "t.h5.sig:1: expected 'mpr-map-signature 1'" match "$T/t.h5" --trusted-keys "$T/a.pub.pem"

# Bad keys.
expect_fail 1 "--trusted-keys: .*q.csv: no '-----BEGIN PUBLIC KEY-----' block" \
  match "$T/m.h5" --trusted-keys "$T/q.csv"
expect_fail 1 "--sign-key: .*q.csv: not a PEM private key" \
  "$TOOLS/maptrim" "$T/m.h5" -o "$T/x.h5" --sign-key "$T/q.csv"
[ ! -e "$T/x.h5" ] || fail "maptrim wrote with a bad key"
openssl genpkey -algorithm ec -pkeyopt ec_paramgen_curve:P-256 -out "$T/ec.pem" 2>/dev/null
expect_fail 1 "ec.pem: a id-ecPublicKey key, not Ed25519|ec.pem: a .* key, not Ed25519" "$S" --key "$T/ec.pem" "$T/m.h5"

# Ship: trim with --drop-sources, signed by the tool that wrote it.
ABS=$(info "$T/m.h5" 'j["sources"]["absolute_paths"]')
[ "$ABS" -gt 240 ] || fail "the built map should carry absolute paths, has $ABS"
"$TOOLS/maptrim" "$T/m.h5" -o "$T/h1.h5" --frames 0:120 --drop-sources --sign-key "$T/a.pem" \
  | grep -q "signed: *by key $KEY_A" || fail "maptrim --sign-key output"
"$TOOLS/maptrim" "$T/m.h5" -o "$T/h2.h5" --frames 120: --drop-sources --sign-key "$T/a.pem" >/dev/null
for h in h1 h2; do match "$T/$h.h5" --trusted-keys "$T/a.pub.pem" >/dev/null; done
[ "$(info "$T/h1.h5" 'j["sources"]["absolute_paths"]')" = 0 ] || fail "trimmed map keeps absolute paths"
"$TOOLS/mapinfo" "$T/h1.h5" | grep -q "0 absolute paths" || fail "mapinfo text"
"$PY" - "$T/m.h5" "$T/h1.h5" "$T" <<'PYEOF'
import sys, h5py
a, b, tmp = sys.argv[1:4]
dec = lambda ds: [x.decode() if isinstance(x, bytes) else x for x in ds[()]]
with h5py.File(a) as fa, h5py.File(b) as fb:
    src_a, src_b = dec(fa["frames/color_source"]), dec(fb["frames/color_source"])
    assert len(src_b) == 120
    # Relative names: the part below the segment's common image folder.
    assert all(s.startswith("/") for s in src_a[:120]), src_a[:2]
    assert all(sa.endswith("/" + sb) and not sb.startswith("/") for sa, sb in zip(src_a, src_b)), src_b[:3]
    assert src_b[0] == "images-14500.png", src_b[0]
    ids_a, ids_b = dec(fa["frames/id"]), dec(fb["frames/id"])
    # This map names its frames by relative ids (ids holding survey paths are stripped in
    # mpr_map_sign_tests): stripping leaves them exactly as they were.
    assert not any(i.startswith("/") or "//" in i for i in ids_a), ids_a[:2]
    assert ids_b == ids_a[:120], ids_b[:3]
    # Hashes kept: the build's input digests are still there, paths now file names.
    def inputs(f):
        out = []
        for k in sorted(f["provenance"].keys(), key=int):
            g = f["provenance"][k]
            if "input_sha256" in g:
                out += list(zip(dec(g["input_path"]), dec(g["input_sha256"])))
        return out
    ia, ib = inputs(fa), inputs(fb)
    assert [h for _, h in ia] == [h for _, h in ib][:len(ia)], (ia, ib)
    assert all("/" not in p for p, _ in ib), ib
    assert not any(tmp in s for s in dec(fb["segments/source"]))
    # Nothing anywhere in the file names the survey folder (the test's temporary folder or
    # the source tree).
raw = open(b, "rb").read()
assert tmp.encode() not in raw and b"/examples/nordland" not in raw
PYEOF
# Merge the two shipped halves back, signed: accepted, all frames, and the same segments as a
# merge of the halves trimmed without --drop-sources (stripping changes no segment logic).
"$TOOLS/mapmerge" "$T/h1.h5" "$T/h2.h5" -o "$T/merged.h5" --sign-key "$T/a.pem" >/dev/null
match "$T/merged.h5" --trusted-keys "$T/a.pub.pem" >/dev/null
"$TOOLS/maptrim" "$T/m.h5" -o "$T/p1.h5" --frames 0:120 >/dev/null
"$TOOLS/maptrim" "$T/m.h5" -o "$T/p2.h5" --frames 120: >/dev/null
"$TOOLS/mapmerge" "$T/p1.h5" "$T/p2.h5" -o "$T/plain.h5" >/dev/null
[ "$(info "$T/merged.h5" 'j["frames"]')" = 240 ] || fail "merged frames"
[ "$(info "$T/merged.h5" '[(s["name"], s["frame_count"]) for s in j["segments"]]')" = \
  "$(info "$T/plain.h5" '[(s["name"], s["frame_count"]) for s in j["segments"]]')" ] || fail "segments"
# The merge records where its two inputs lay (so strip last: maptrim --drop-sources).
[ "$(info "$T/merged.h5" 'j["sources"]["absolute_paths"]')" = 2 ] || fail "merged paths"
[ "$(info "$T/merged.h5" 'j["signature"]["key_id"]')" = "$KEY_A" ] || fail "merged key"
# Rewritten without --sign-key: the stale signature is removed, so the map reads as unsigned.
"$TOOLS/mapmerge" "$T/h1.h5" "$T/h2.h5" -o "$T/merged.h5" >/dev/null
[ ! -e "$T/merged.h5.sig" ] || fail "stale signature left"
expect_fail 1 "unsigned map" match "$T/merged.h5" --trusted-keys "$T/a.pub.pem"

# mapbuild signs a map as it builds it (--sign-key), and a rebuild without the key removes the
# signature of the map it replaces (a walk of 30 frames: quick to build three times).
sed -n '1,30s|^|'"$EX"'/|p' "$EX/summer.txt" >"$T/summer30.txt"
{ head -1 "$EX/gps_summer.csv"; sed -n '2,31s|^|'"$EX"'/|p' "$EX/gps_summer.csv"; } >"$T/gps30.csv"
"$TOOLS/mapimport" --images "$T/summer30.txt" --gnss "$T/gps30.csv" --name summer \
  -o "$T/summer.csv" 2>/dev/null
build() {
  "$TOOLS/mapbuild" --traversal "$T/summer.csv" -o "$T/built.h5" --channels gist/color \
    --image-size 64x32 --gist-internal-width 64 --gist-internal-height 32 --no-calibration -q "$@"
}
expect_fail 1 "--sign-key: .*q.csv: not a PEM private key" build --sign-key "$T/q.csv"
[ ! -e "$T/built.h5" ] || fail "mapbuild built with an unusable key"
build --sign-key "$T/a.pem"
[ "$(info "$T/built.h5" 'j["signature"]["key_id"]')" = "$KEY_A" ] || fail "mapbuild --sign-key"
match "$T/built.h5" --trusted-keys "$T/a.pub.pem" >/dev/null
build
[ ! -e "$T/built.h5.sig" ] || fail "mapbuild left the replaced map's signature"
expect_fail 1 "unsigned map" match "$T/built.h5" --trusted-keys "$T/a.pub.pem"

# The Python module refuses the same way (when it is built).
if [ -d "$BUILD/python" ]; then
  cp "$T/m.h5" "$T/t.h5"; cp "$T/m.h5.sig" "$T/t.h5.sig"
  "$PY" -c 'import sys; p = sys.argv[1]; b = bytearray(open(p, "rb").read()); b[5000] ^= 1; open(p, "wb").write(b)' "$T/t.h5"
  PYTHONPATH="$BUILD/python" "$PY" - "$T" <<'PYEOF'
import sys, mpr
t = sys.argv[1]
pub = [t + "/a.pub.pem"]
mpr.Matcher(t + "/m.h5", trusted_keys=pub)
assert mpr.read_map(t + "/h1.h5", trusted_keys=pub).num_frames == 120
for path, text in [(t + "/t.h5", "content differs from what was signed"),
                   (t + "/merged.h5", "unsigned map")]:
    for f in (lambda: mpr.Matcher(path, trusted_keys=pub), lambda: mpr.read_map(path, trusted_keys=pub)):
        try:
            f()
        except mpr.Error as e:
            assert text in str(e), str(e)
        else:
            raise AssertionError("accepted " + path)
try:
    mpr.Matcher(t + "/m.h5", trusted_keys=[t + "/b.pub.pem"])
    raise AssertionError("wrong key accepted")
except mpr.Error as e:
    assert "not in the trusted key set" in str(e) and e.code == "mismatch", (str(e), e.code)
PYEOF
fi
# Tools that rewrite a signed map in place (mapcalibrate, mapindex, maptune --write) remove the
# signature the new content would fail, and say so.
cp "$T/m.h5" "$T/re.h5"
"$S" --key "$T/a.pem" "$T/re.h5" >/dev/null
[ -f "$T/re.h5.sig" ] || fail "no signature to go stale"
"$TOOLS/mapcalibrate" "$T/re.h5" >/dev/null 2>"$T/re_err.txt" || fail "mapcalibrate on a signed map"
[ ! -e "$T/re.h5.sig" ] || fail "mapcalibrate left a stale signature"
grep -q "note: removed .*re.h5.sig: the map changed" "$T/re_err.txt" || fail "mapcalibrate: no notice"
"$S" --key "$T/a.pem" "$T/re.h5" >/dev/null
"$TOOLS/mapindex" "$T/re.h5" >/dev/null 2>"$T/re_err.txt" || fail "mapindex on a signed map"
[ ! -e "$T/re.h5.sig" ] || fail "mapindex left a stale signature"
echo "mapsign test passed"
