#!/usr/bin/env bash
# mapbuild / mapvocab end to end on real images: help, builds, config file, thread
# determinism, vocabulary reuse, shards, SIGINT cleanup, CLI failures.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
BIN=$1
need_dataset "$DATA/gardens_point"
T=$TMP

head -n 12 "$DATA/gardens_point/day_left.txt" | sed "s|^|$DATA/gardens_point/|" > "$T/db.txt"
head -n 8 "$DATA/gardens_point/day_right.txt" | sed "s|^|$DATA/gardens_point/|" > "$T/q.txt"

# --help documents options with units.
"$BIN/mapbuild" --help > "$T/help"
grep -q -- "--gnss-radius-m" "$T/help" || fail "help lacks --gnss-radius-m"
grep -q "metres" "$T/help" || fail "help lacks units"
"$BIN/mapvocab" --help >"$TMP/help.txt" && grep -q -- "--branching" "$TMP/help.txt" || fail "mapvocab help"

# A build with all color channels, validated by mapinfo.
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/a.h5" --channels gist/color,ldb/color,bow/color \
  --vocab-branching 4 --vocab-depth 3 --threads 1 --quiet
"$BIN/mapinfo" "$T/a.h5" --validate > /dev/null
"$BIN/mapinfo" "$T/a.h5" --json > "$T/a.json"
/usr/bin/python3 - "$T/a.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
names = sorted(c["name"] for c in j["channels"])
assert names == ["bow/color", "gist/color", "ldb/color"], names
assert j["frames"] == 12, j["frames"]
PY

# Same bytes in the descriptor datasets with 2 threads.
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/b.h5" --channels gist/color,ldb/color,bow/color \
  --vocab-branching 4 --vocab-depth 3 --threads 2 --quiet
for ds in /channels/gist/color/data /channels/ldb/color/data /channels/bow/color/word \
          /channels/bow/color/weight /vocabulary/node_descriptor /vocabulary/node_parent \
          /vocabulary/word_idf; do
  h5diff -q "$T/a.h5" "$T/b.h5" "$ds" "$ds" || fail "$ds differs between 1 and 2 threads"
done

# Options from a config file (CLI11 TOML/INI).
cat > "$T/build.toml" <<CFG
channels = "gist/color"
image-size = "160x120"
gnss-radius-m = 20
CFG
"$BIN/mapbuild" --config "$T/build.toml" --traversal "$T/db.txt" -o "$T/c.h5" --quiet
# A misspelt key is refused, not dropped (the map would be built at the default size).
printf 'imgae-size = "320x240"\n' > "$T/typo.toml"
if "$BIN/mapbuild" --config "$T/typo.toml" --traversal "$T/db.txt" -o "$T/typo.h5" --quiet \
    2>"$T/typo.err"; then
  fail "mapbuild accepted a config file with an unknown key"
fi
grep -q "imgae" "$T/typo.err" || { cat "$T/typo.err"; fail "the config error does not name the key"; }
[ ! -e "$T/typo.h5" ] || fail "a refused config wrote a map"
"$BIN/mapinfo" "$T/c.h5" --json > "$T/c.json"
/usr/bin/python3 - "$T/c.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert [c["name"] for c in j["channels"]] == ["gist/color"], j["channels"]
assert j["matcher"]["gnss_radius_m"] == 20, j["matcher"]
PY

# A vocabulary from mapvocab is reused (same fingerprint in the map).
"$BIN/mapvocab" --traversal "$T/db.txt" --traversal "$T/q.txt" -o "$T/vocab.h5" \
  --branching 4 --depth 3 --quiet
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/d.h5" --channels bow/color \
  --vocabulary "$T/vocab.h5" --quiet
h5diff -q "$T/vocab.h5" "$T/d.h5" /vocabulary/node_descriptor /vocabulary/node_descriptor \
  || fail "map vocabulary differs from the reused one"

# Shards: 2 of 2, each a valid map; together all frames.
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/s1.h5" --channels gist/color --shard 1/2 --quiet
"$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/s2.h5" --channels gist/color --shard 2/2 --quiet
n1=$("$BIN/mapinfo" "$T/s1.h5" --json | /usr/bin/python3 -c 'import json,sys; print(json.load(sys.stdin)["frames"])')
n2=$("$BIN/mapinfo" "$T/s2.h5" --json | /usr/bin/python3 -c 'import json,sys; print(json.load(sys.stdin)["frames"])')
[ $((n1 + n2)) -eq 12 ] || fail "shards hold $n1 + $n2 frames, expected 12"
if [ -x "$BIN/mapmerge" ]; then
  "$BIN/mapmerge" "$T/s1.h5" "$T/s2.h5" -o "$T/merged.h5" > /dev/null
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/whole.h5" --channels gist/color --quiet
  for ds in /channels/gist/color/data /frames/id /segments/first_frame /segments/frame_count \
            /grid/frame_index; do
    h5diff -q "$T/whole.h5" "$T/merged.h5" "$ds" "$ds" || fail "merged shards differ in $ds"
  done
fi

# SIGINT during a build: no output, no temporary file left.
sed "s|^|$DATA/gardens_point/|" "$DATA/gardens_point/day_left.txt" > "$T/all.txt"
mkdir "$T/int"
# (Job control on while it starts: a script's background job would start with SIGINT ignored,
# which the tools respect.)
set -m
"$BIN/mapbuild" --traversal "$T/all.txt" -o "$T/int/map.h5" --channels gist/color,ldb/color \
  --threads 1 --quiet &
pid=$!
set +m
sleep 1.5
kill -INT $pid || true
set +e; wait $pid; rc=$?; set -e
if [ -e "$T/int/map.h5" ]; then
  "$BIN/mapinfo" "$T/int/map.h5" --validate > /dev/null || fail "partial map after SIGINT"
else
  [ $rc -ne 0 ] || fail "interrupted build exited 0 without output"
fi
leftover=$(find "$T/int" -name '*.tmp-*' | wc -l)
[ "$leftover" -eq 0 ] || fail "temporary files left after SIGINT: $(ls -a "$T/int")"

# A traversal with depth for all frames but one (real 7-Scenes RGB-D frames): the default
# channels leave depth out and say so; asking for a depth channel names the frame.
S="$DATA/sevenscenes_stairs_mini/seq-01"
need_dataset "$S"
{
  echo "frame_id,timestamp_s,color,depth"
  for k in 0 1 2; do
    d="$S/frame-00000$k.depth.png"
    [ "$k" = 1 ] && d=""
    echo "f$k,$k,$S/frame-00000$k.color.jpg,$d"
  done
} > "$T/rgbd_gap.csv"
"$BIN/mapbuild" --traversal "$T/rgbd_gap.csv" -o "$T/rgbd_gap.h5" --image-size 64x48 \
  --vocab-branching 4 --vocab-depth 2 2>"$T/rgbd_err" >/dev/null ||
  { cat "$T/rgbd_err" >&2; fail "default build of a traversal with a depth gap"; }
grep -q 'no depth channels: 2 frames have depth images but not all (.*frame 1 (.f1.) has none)' \
  "$T/rgbd_err" ||
  { cat "$T/rgbd_err" >&2; fail "no warning about the frames without depth"; }
expect_fail 1 'gist/depth needs depth images but traversal .* has none for 1 of its 3 frames, the first frame 1 \(.f1.\)' \
  "$BIN/mapbuild" --traversal "$T/rgbd_gap.csv" -o "$T/x.h5" --channels gist/depth --image-size 64x48

# CLI failures: exit 1 with a message naming the problem; nothing written.
# The map never replaces a file the run reads: one of its survey images (checked once the
# traversal is read, before any descriptor), its config file.
cp "$(sed -n 2p "$T/db.txt")" "$T/Image001.jpg"
sed "2s|.*|$T/Image001.jpg|" "$T/db.txt" >"$T/own.txt"
IMG_SHA=$(sha256sum <"$T/Image001.jpg")
expect_fail 1 "output .*Image001.jpg is an image of traversal .*own.txt \\(frame 1," \
  "$BIN/mapbuild" --traversal "$T/own.txt" -o "$T/Image001.jpg" --channels gist/color
[ "$(sha256sum <"$T/Image001.jpg")" = "$IMG_SHA" ] || fail "mapbuild wrote over a survey image"
printf 'traversal = ["%s"]\noutput = "%s"\nchannels = "gist/color"\n' "$T/db.txt" "$T/own.toml" \
  >"$T/own.toml"
expect_fail 1 "-o .*own.toml: is an input of this run" "$BIN/mapbuild" --config "$T/own.toml"
grep -q '^channels = "gist/color"$' "$T/own.toml" || fail "mapbuild wrote over its config file"
# Options that contradict each other or are out of range: refused before any work.
expect_fail 105 "--threads: Value 100000 not in range 0 to 256" \
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --threads 100000
expect_fail 108 "--vocabulary excludes --vocab-depth" \
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --vocabulary "$T/a.h5" --vocab-depth 3
expect_fail 107 "--cnn-config requires --cnn-model" \
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --cnn-config "$T/deploy.prototxt"
expect_fail 1 "matcher.n_q: 1001 is outside \\[1, 1000\\]" \
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --n-q 1001
expect_fail 1 "bow/depth" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --channels bow/depth
expect_fail 1 "nosuch" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --channels nosuch/color
expect_fail 1 "image-size" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --image-size 320by240
expect_fail 1 "shard" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --shard 3/2
expect_fail 1 "missing.txt" "$BIN/mapbuild" --traversal "$T/missing.txt" -o "$T/x.h5"
expect_fail 1 "depth" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --channels gist/depth
expect_fail 1 "vocabulary" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" \
  --channels bow/color --shard 1/2
expect_fail 1 "input" "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/db.txt"
# A working size too small for ORB keypoints: the vocabulary error says which frames at what size.
expect_fail 1 "ORB features of [0-9]+ frames at the working size 16x16 px .*no descriptors in any image" \
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --channels bow/color --image-size 16x16
expect_fail 1 "ann_index: not with shards .*index the merged map \(mapindex\)" \
  "$BIN/mapbuild" --traversal "$T/db.txt" -o "$T/x.h5" --channels gist/color --shard 1/2 --ann hnsw
[ ! -e "$T/x.h5" ] || fail "a failed build left $T/x.h5"
set +e; "$BIN/mapbuild" -o "$T/x.h5" 2>/dev/null; rc=$?; set -e
[ $rc -ne 0 ] && [ $rc -ne 1 ] || fail "missing --traversal should be a CLI11 usage error, got $rc"
# A fix that cannot be projected onto the map's UTM zone (the far side of the earth: a GPS
# glitch) is named by its traversal file and frame id.
{
  echo "frame_id,timestamp_s,color,lat_deg,lon_deg"
  k=0
  while read -r p; do
    lon=153.03; [ $k -eq 3 ] && lon=-27.0
    echo "f$k,$k,$p,-27.47$k,$lon"; k=$((k + 1))
  done < <(head -n 6 "$T/db.txt")
} > "$T/far.csv"
expect_fail 1 "far.csv: frame 'f3' \(lat -27.473, lon -27\) in the map's UTM zone 56S: .*cannot be projected" \
  "$BIN/mapbuild" --traversal "$T/far.csv" -o "$T/x.h5" --channels gist/color --quiet
# --skip-bad-frames skips an unreadable or missing image in a list or a manifest (one corrupt
# JPEG or one lost file must not stop the build) and records it in the provenance; without the
# flag it is an error.
mkdir -p "$T/bad"
echo "not a JPEG" > "$T/bad/broken.jpg"
{
  head -n 3 "$T/db.txt"; echo "$T/bad/broken.jpg"; sed -n 4,5p "$T/db.txt"
  echo "$T/bad/missing.jpg"; sed -n 6p "$T/db.txt"
} > "$T/withbad.txt"
{
  echo "frame_id,timestamp_s,color"
  k=0
  while read -r p; do echo "f$k,$k,$p"; k=$((k + 1)); done < "$T/withbad.txt"
} > "$T/withbad.csv"
for input in withbad.txt withbad.csv; do
  expect_fail 1 "broken.jpg.* cannot be read" "$BIN/mapbuild" --traversal "$T/$input" \
    -o "$T/skip.h5" --channels gist/color --quiet
  "$BIN/mapbuild" --traversal "$T/$input" -o "$T/skip.h5" --channels gist/color,bow/color \
    --vocab-branching 4 --vocab-depth 2 --skip-bad-frames --quiet
  "$BIN/mapinfo" "$T/skip.h5" --json > "$T/skip.json"
  "$PY" - "$T/skip.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert j["frames"] == 6, j["frames"]
def find(o):
    if isinstance(o, dict):
        for k, v in o.items():
            if k == "skipped_frames":
                return v
            r = find(v)
            if r is not None:
                return r
    if isinstance(o, list):
        for v in o:
            r = find(v)
            if r is not None:
                return r
skipped = find(j)
assert skipped and len(skipped) == 2, skipped
assert "broken.jpg" in skipped[0] and "missing.jpg" in skipped[1], skipped
PY
done

echo "mapbuild tests passed"
