#!/usr/bin/env bash
# Bad-input table: malformed inputs to mapimport, mapbuild, mapmatch and mapinfo. Each
# row runs one tool on one bad input and checks exit code 1 and a specific message on stderr
# (the messages are listed in README.md, "Error messages"). Hand-crafted untrusted maps
# (craft_bad_maps.py: out-of-range grid offsets, BoW word ids beyond the vocabulary, segment
# bounds beyond the frames, descriptor dimensions disagreeing with the extractor, a flipped
# bit in a descriptor chunk) must be refused by mapinfo --validate and by mapmatch with a message
# naming the HDF5 object; extractor parameters that disagree with the stored dimension and a
# zero-frame map (valid by the schema, so mapinfo describes it) are refused by mapmatch.
# mapimport --video rows: a file that is not a video, a truncated video (and the frames before
# the damage kept with --skip-bad-frames), GNSS logs without usable points, gpsbabel missing, a
# log that does not overlap the video.
#   bad_input_test.sh TOOLS_DIR MAKE_TEST_VIDEO
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
MKVIDEO=$2
SRC=${MPR_SOURCE_DIR:-$(cd "$(dirname "$0")/../.." && pwd)}
PNG="$PY $SRC/tests/tools/write_test_png.py"
DATA=$DATA/gardens_point
need_dataset "$DATA/day_left.txt"
T=$TMP
ROWS=0
FAILED=0

# expect NAME PATTERN CMD...: CMD must exit 1 and print a line matching the extended regular
# expression PATTERN on stderr.
expect() {
  local name=$1 pattern=$2
  shift 2
  local rc=0
  "$@" >"$T/out.txt" 2>"$T/err.txt" || rc=$?
  ROWS=$((ROWS + 1))
  if [ $rc -ne 1 ]; then
    echo "FAIL [$name]: exit $rc, expected 1; stderr: $(head -c 600 "$T/err.txt")" >&2
    FAILED=$((FAILED + 1))
  elif ! grep -Eq "$pattern" "$T/err.txt"; then
    echo "FAIL [$name]: stderr does not match /$pattern/: $(head -c 600 "$T/err.txt")" >&2
    FAILED=$((FAILED + 1))
  else
    echo "ok [$name]: $(grep -E "$pattern" "$T/err.txt" | head -1 | sed "s|$T/||g" | cut -c1-220)"
  fi
}

# ---- inputs ---------------------------------------------------------------------------------
mkdir -p "$T/img"
for i in 0 1 2 3 4 5; do
  cp "$(sed -n "$((i + 1))p" "$DATA/day_left.txt" | sed "s|^|$DATA/|")" "$T/img/f$i.jpg"
done
ls "$T"/img/f*.jpg > "$T/good.txt"
: > "$T/empty.txt"
: > "$T/empty.csv"
printf 'frame_file,lat_deg,lon_deg\n' > "$T/gnss_header_only.csv"
printf 'frame_file,latitude\nf0.jpg,1.0\n' > "$T/gnss_wrong_columns.csv"
printf 'frame_file,lat_deg,lon_deg\nf0.jpg,nan,153.0\n' > "$T/gnss_nan.csv"
printf 'frame_file,lat_deg,lon_deg\nf0.jpg,95.0,153.0\n' > "$T/gnss_lat_range.csv"
printf 'frame_file,lat_deg,lon_deg\nf0.jpg,-27.0,200.0\n' > "$T/gnss_lon_range.csv"
printf 'frame_file,lat_deg,lon_deg\nf0.jpg,-27.0\n' > "$T/gnss_short_row.csv"
printf 'frame_file,lat_deg,lon_deg\nnope.jpg,-27.0,153.0\n' > "$T/gnss_unknown_image.csv"
printf 'frame_id,timestamp_s,color\n' > "$T/manifest_no_frames.csv"
printf 'frame_id,timestamp_s,color\nf0,0,%s,extra\n' "$T/img/f0.jpg" > "$T/manifest_wrong_count.csv"
printf 'frame_id,timestamp_s,picture\nf0,0,%s\n' "$T/img/f0.jpg" > "$T/manifest_wrong_column.csv"
printf 'frame_id,timestamp_s,color,lat_deg,lon_deg\nf0,0,%s,nan,153\n' "$T/img/f0.jpg" > "$T/manifest_nan.csv"
printf 'frame_id,timestamp_s,color,lat_deg,lon_deg\nf0,0,%s,-91,153\n' "$T/img/f0.jpg" > "$T/manifest_lat.csv"
# Images of the wrong type or size: text named .png, 16-bit color, a 4-channel PNG, a 1x1 image.
echo "not an image" > "$T/img/text.png"
$PNG "$T/img/color16.png" 64 48 16 3
$PNG "$T/img/rgba.png" 64 48 8 4
$PNG "$T/img/tiny.png" 1 1 8 3
$PNG "$T/img/small.png" 40 30 8 3
echo "$T/img/text.png" > "$T/text_list.txt"
printf '%s\n' "$T/img/f0.jpg" "$T/img/color16.png" "$T/img/f1.jpg" > "$T/color16_list.txt"
printf '%s\n' "$T/img/f0.jpg" "$T/img/tiny.png" "$T/img/f1.jpg" > "$T/tiny_list.txt"
printf '%s\n' "$T/img/small.png" > "$T/small_list.txt"
# A real JPEG cut in the middle of its scan data (libjpeg only warns: "Premature end of JPEG").
head -c "$(($(wc -c < "$T/img/f2.jpg") / 2))" "$T/img/f2.jpg" > "$T/img/cut.jpg"
printf '%s\n' "$T/img/f0.jpg" "$T/img/cut.jpg" "$T/img/f1.jpg" > "$T/cut_list.txt"
# Depth: three color frames, two depth images (missing modality for one frame).
$PNG "$T/img/d0.png" 64 48 16 1
$PNG "$T/img/d1.png" 64 48 16 1
$PNG "$T/img/d_rgb.png" 64 48 8 3
printf '%s\n' "$T/img/d0.png" "$T/img/d1.png" > "$T/depth2.txt"
head -3 "$T/good.txt" > "$T/good3.txt"
printf '%s\n' "$T/img/d0.png" "$T/img/d1.png" "$T/img/d_rgb.png" > "$T/depth_rgb.txt"

# ---- mapimport --------------------------------------------------------------------------------
MI="$TOOLS/mapimport"
# expect_gnss NAME PATTERN FILE: mapimport of the good images with the GNSS CSV $T/FILE.
expect_gnss() { expect "$1" "$2" "$MI" --images "$T/good.txt" --gnss "$T/$3" -o "$T/m.csv"; }
# expect_manifest NAME PATTERN FILE: mapimport of the manifest $T/FILE.
expect_manifest() { expect "$1" "$2" "$MI" --traversal "$T/$3" -o "$T/m.csv"; }
expect "mapimport: empty image list" "image list has no entries" \
  "$MI" --images "$T/empty.txt" -o "$T/m.csv"
expect_gnss "mapimport: empty GNSS CSV" "gnss.*|empty" empty.csv
expect_gnss "mapimport: GNSS wrong columns" "lat_deg|lon_deg|column" gnss_wrong_columns.csv
expect_gnss "mapimport: GNSS NaN latitude" "gnss_nan.csv:2" gnss_nan.csv
expect_gnss "mapimport: GNSS latitude 95" "gnss_lat_range.csv:2.*(range|95)" gnss_lat_range.csv
expect_gnss "mapimport: GNSS longitude 200" "gnss_lon_range.csv:2.*(range|200)" gnss_lon_range.csv
expect_gnss "mapimport: GNSS short row" "gnss_short_row.csv:2" gnss_short_row.csv
expect_gnss "mapimport: GNSS row naming an unknown image" "gnss_unknown_image.csv:2.*nope.jpg" gnss_unknown_image.csv
expect_manifest "mapimport: empty manifest file" "empty.txt" empty.txt
expect_manifest "mapimport: manifest without frames" "manifest_no_frames.csv.*(no frames|empty)" manifest_no_frames.csv
expect_manifest "mapimport: manifest wrong field count" "manifest_wrong_count.csv:2" manifest_wrong_count.csv
expect_manifest "mapimport: manifest NaN latitude" "manifest_nan.csv:2" manifest_nan.csv
expect_manifest "mapimport: manifest latitude -91" "manifest_lat.csv:2" manifest_lat.csv
expect "mapimport: text file named .png" "text.png.*no image decoder" \
  "$MI" --images "$T/text_list.txt" -o "$T/m.csv"
expect "mapimport --decode-images: truncated JPEG" "cut_list.txt:2: color image .*cut.jpg.: truncated JPEG: its [0-9]+ bytes end before the end-of-image marker" \
  "$MI" --images "$T/cut_list.txt" --decode-images -o "$T/m.csv"
expect "mapimport: depth count differs from color" "depth" \
  "$MI" --images "$T/good3.txt" --depth "$T/depth2.txt" -o "$T/m.csv"
expect "mapimport: 3-channel depth image" "d_rgb.png.*channel" \
  "$MI" --images "$T/good3.txt" --depth "$T/depth_rgb.txt" --decode-images -o "$T/m.csv"

# ---- mapimport --video ------------------------------------------------------------------------
# A derived 3 s MJPG video (the six real frames, 5 video frames each at 10 fps), a hand-made
# 5-point GPX track over the same seconds, and damaged or unusable variants.
"$MKVIDEO" --list "$T/good.txt" -o "$T/v.avi" --fps 10 --hold 5 --fourcc MJPG >/dev/null
head -c $(($(stat -c %s "$T/v.avi") / 2)) "$T/v.avi" > "$T/trunc.avi"
echo "not a video" > "$T/notvideo.mp4"
{
  echo '<gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>'
  for s in 0 1 2 3 4; do
    echo "<trkpt lat=\"-27.4773\" lon=\"153.028$s\"><time>2020-01-01T00:00:0${s}Z</time></trkpt>"
  done
  echo '</trkseg></trk></gpx>'
} > "$T/walk.gpx"
echo '<gpx version="1.1"><wpt lat="1" lon="2"/></gpx>' > "$T/wpt.gpx"
printf '%s\r\n' '$GPGGA,000000.00,2728.638,S,15301.698,E,1,08,1.0,10.0,M,0.0,M,,*00' \
  '$GPRMC,000000.00,A,2728.638,S,15301.698,E,0.0,0.0,010120,,,A*00' \
  '$GPGGA,000001.00,2728.638,S,15301.698,E,1,08,1.0,10.0,M,0.0,M,,*00' > "$T/badsum.nmea"
printf 'FIT?' > "$T/x.fit"
V=(--video-start-utc 2020-01-01T00:00:00Z --every-s 0.5)
expect "mapimport: a file that is not a video" "notvideo.mp4: cannot be opened as a video" \
  "$MI" --video "$T/notvideo.mp4" --gnss-log "$T/walk.gpx" "${V[@]}" --frames-dir "$T/vf" -o "$T/v.csv"
expect "mapimport: truncated video" "trunc.avi: truncated or damaged: decoding stopped after [0-9]+ of the 30 frames the container lists" \
  "$MI" --video "$T/trunc.avi" --gnss-log "$T/walk.gpx" "${V[@]}" --frames-dir "$T/vf" -o "$T/v.csv"
if [ -e "$T/v.csv" ] || [ -n "$(ls -A "$T/vf" 2>/dev/null)" ]; then
  echo "FAIL [mapimport: truncated video left files behind]" >&2
  FAILED=$((FAILED + 1))
fi
ROWS=$((ROWS + 1))
if "$MI" --video "$T/trunc.avi" --gnss-log "$T/walk.gpx" "${V[@]}" --frames-dir "$T/vf" \
     -o "$T/v.csv" --skip-bad-frames >"$T/out.txt" 2>"$T/err.txt" &&
   grep -q "the frames before it are kept" "$T/err.txt" &&
   [ "$(grep -vc '^#' "$T/v.csv")" -gt 1 ] && [ "$(grep -vc '^#' "$T/v.csv")" -lt 7 ]; then
  echo "ok [mapimport: truncated video with --skip-bad-frames keeps $(($(grep -vc '^#' "$T/v.csv") - 1)) frames]"
else
  echo "FAIL [mapimport: truncated video with --skip-bad-frames]: $(cat "$T/err.txt")" >&2
  FAILED=$((FAILED + 1))
fi
ROWS=$((ROWS + 1))
expect "mapimport: GPX without track points" "wpt.gpx: GPX has no track points .*1 waypoint" \
  "$MI" --video "$T/v.avi" --gnss-log "$T/wpt.gpx" "${V[@]}" --frames-dir "$T/vf2" -o "$T/v2.csv"
expect "mapimport: NMEA with bad checksums only" "badsum.nmea: no usable fix \(0 fixes from 3 lines; skipped: 3 bad checksum\)" \
  "$MI" --video "$T/v.avi" --gnss-log "$T/badsum.nmea" "${V[@]}" --frames-dir "$T/vf2" -o "$T/v2.csv"
expect "mapimport: gpsbabel not installed" "x.fit: reading format 'garmin_fit' needs the gpsbabel program, which was not found" \
  env PATH=/nonexistent "$MI" --video "$T/v.avi" --gnss-log "$T/x.fit" "${V[@]}" --frames-dir "$T/vf2" -o "$T/v2.csv"
expect "mapimport: log and video do not overlap" "the GNSS log .*walk.gpx \(2020-01-01T00:00:00.000Z .. 2020-01-01T00:00:04.000Z\) does not overlap the video .*v.avi \(2021-01-01T00:00:00.000Z .. 2021-01-01T00:00:03.000Z" \
  "$MI" --video "$T/v.avi" --gnss-log "$T/walk.gpx" --video-start-utc 2021-01-01T00:00:00Z \
  --every-s 0.5 --frames-dir "$T/vf2" -o "$T/v2.csv"
[ ! -e "$T/v2.csv" ] || { echo "FAIL: a failed video import left $T/v2.csv" >&2; FAILED=$((FAILED + 1)); }

# ---- mapbuild ---------------------------------------------------------------------------------
MB="$TOOLS/mapbuild"
B=(--channels gist/color,ldb/color --image-size 64x48 --threads 1 -q)
expect "mapbuild: 16-bit color image" "color16_list.txt:2: color image '.*color16.png' is a 16-bit PNG \(a depth image\?\); color images must be 8-bit" \
  "$MB" --traversal "$T/color16_list.txt" -o "$T/b.h5" "${B[@]}"
expect "mapbuild: truncated JPEG" "cut.jpg: truncated JPEG: its [0-9]+ bytes end before the end-of-image marker" \
  "$MB" --traversal "$T/cut_list.txt" -o "$T/b.h5" "${B[@]}"
expect "mapbuild: text file named .png" "text.png" \
  "$MB" --traversal "$T/text_list.txt" -o "$T/b.h5" "${B[@]}"
expect "mapbuild: 1x1 image" "tiny.png.*1x1 px, smaller than the 8x8 px minimum" \
  "$MB" --traversal "$T/tiny_list.txt" -o "$T/b.h5" "${B[@]}"
expect "mapbuild: a 40x30 image at a 640x480 working size" "small.png.*40x30 px.*more than 8x" \
  "$MB" --traversal "$T/small_list.txt" -o "$T/b.h5" --channels gist/color --image-size 640x480 -q
expect "mapbuild: depth channel without depth images" "depth" \
  "$MB" --traversal "$T/good3.txt" --channels gist/depth -o "$T/b.h5" --image-size 64x48 -q
expect "mapbuild: infrared channel without infrared images" "infrared" \
  "$MB" --traversal "$T/good3.txt" --channels ldb/infrared -o "$T/b.h5" --image-size 64x48 -q
expect "mapbuild: image size 0x48" "image_width|image size|0x48" \
  "$MB" --traversal "$T/good3.txt" -o "$T/b.h5" --channels gist/color --image-size 0x48 -q
expect "mapbuild: empty traversal list" "image list has no entries" \
  "$MB" --traversal "$T/empty.txt" -o "$T/b.h5" "${B[@]}"
expect "mapbuild: GNSS CSV as traversal" "csv" \
  "$MB" --traversal "$T/gnss_nan.csv" -o "$T/b.h5" "${B[@]}"
[ ! -e "$T/b.h5" ] || { echo "FAIL: a failed mapbuild left $T/b.h5" >&2; FAILED=$((FAILED + 1)); }

# ---- a good map (real images), then untrusted copies of it ------------------------------------
# Six real frames with synthetic GNSS fixes 5.5 m apart (so the map has a grid index).
{
  echo "frame_id,timestamp_s,color,lat_deg,lon_deg"
  for i in 0 1 2 3 4 5; do
    awk -v i=$i -v p="$T/img/f$i.jpg" 'BEGIN { printf "f%d,%d,%s,%.6f,153.028300\n", i, i, p, -27.4773 + i * 0.00005 }'
  done
} > "$T/good_gnss.csv"
"$MB" --traversal "$T/good_gnss.csv" -o "$T/good.h5" --channels gist/color,ldb/color,bow/color \
  --vocab-branching 6 --vocab-depth 3 --threads 2 -q
"$TOOLS/mapinfo" --validate "$T/good.h5" >/dev/null
$PY "$SRC/tests/tools/craft_bad_maps.py" "$T/good.h5" "$T/bad" >/dev/null

MM="$TOOLS/mapmatch"
MP="$TOOLS/mapinfo"
for tool in mapinfo mapmatch; do
  run() {
    if [ "$tool" = mapinfo ]; then "$MP" --validate "$1"; else "$MM" --map "$1" --query "$T/good.txt" -q; fi
  }
  expect "$tool: grid cell_offset out of range" "grid/cell_offset" run "$T/bad/grid_offset.h5"
  expect "$tool: grid frame_index beyond frames" "grid/frame_index" run "$T/bad/grid_frame_index.h5"
  expect "$tool: BoW word id beyond the vocabulary" "channels/bow/color/word" run "$T/bad/bow_word.h5"
  expect "$tool: BoW indptr beyond the entries" "channels/bow/color/indptr" run "$T/bad/bow_indptr.h5"
  expect "$tool: segment beyond the frames" "segments" run "$T/bad/segment_bounds.h5"
  expect "$tool: negative segment start" "segments" run "$T/bad/segment_negative.h5"
  expect "$tool: dimension attribute != data" "channels/gist/color" run "$T/bad/dimension_attr.h5"
  expect "$tool: vocabulary parent out of range" "vocabulary/node_parent" run "$T/bad/vocab_parent.h5"
  expect "$tool: flipped bit in a descriptor chunk" "channels/ldb/color/data" run "$T/bad/flipped_bit.h5"
done
# A map that declares 2^36 frames: an error naming the file, not an exception out of the reader
# or the matching view. Not under AddressSanitizer, whose allocator ends the process on an
# allocation it cannot serve instead of letting it fail (its builds set ASAN_OPTIONS).
if [ -z "${ASAN_OPTIONS:-}" ]; then
  # Under a 4 GB address-space limit, so that the refused allocation fails whatever the
  # kernel's overcommit policy (with overcommit_memory=1 it would be granted and touched).
  limited() { sh -c 'ulimit -v 4000000 && exec "$@"' sh "$@"; }
  expect "mapinfo: map declaring 2^36 frames" "huge_frames.h5: out of memory reading the map" \
    limited "$MP" --validate "$T/bad/huge_frames.h5"
  expect "mapmatch: map declaring 2^36 frames" "huge_frames.h5: out of memory reading the map" \
    limited "$MM" --map "$T/bad/huge_frames.h5" --query "$T/good.txt" -q
else
  echo "skip [map declaring 2^36 frames]: not under AddressSanitizer (it aborts a failed allocation)"
fi
expect "mapmatch: descriptor params disagree with stored dimension" "gist/color.*dimension|dimension.*gist/color" \
  "$MM" --map "$T/bad/dimension_params.h5" --query "$T/good.txt" -q
# A zero-frame map is valid by the schema (N = 0, S = 0): mapinfo describes it, mapmatch refuses.
if "$MP" --validate "$T/bad/zero_frames.h5" | grep -q "frames: *0 "; then
  echo "ok [mapinfo: zero-frame map is valid and described]"
else
  echo "FAIL [mapinfo: zero-frame map]" >&2
  FAILED=$((FAILED + 1))
fi
ROWS=$((ROWS + 1))
expect "mapmatch: zero-frame map" "zero_frames.h5.*no frames" \
  "$MM" --map "$T/bad/zero_frames.h5" --query "$T/good.txt" -q
expect "mapmatch: not an HDF5 file" "good.txt" "$MM" --map "$T/good.txt" --query "$T/good.txt" -q
expect "mapinfo: empty file" "empty.txt" "$MP" "$T/empty.txt"
expect "mapinfo: missing file" "nothere.h5" "$MP" "$T/nothere.h5"
expect "mapmatch: 16-bit color query image" "color16_list.txt:2: color image '.*color16.png' is a 16-bit PNG \(a depth image\?\); color images must be 8-bit" \
  "$MM" --map "$T/good.h5" --query "$T/color16_list.txt" -q
expect "mapmatch: 1x1 query image" "tiny.*1x1 px, smaller than the 8x8 px minimum" \
  "$MM" --map "$T/good.h5" --query "$T/tiny_list.txt" -q
expect "mapmatch: a channel the map does not have" "no channel .gist/depth. in the map" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --channels gist/depth -q
# Ground truth naming map frames beyond the map (a whole traversal's against a map of part of
# it): refused, not counted as "in map".
printf '0,0\n1,1\n2,9\n' > "$T/gt_beyond.csv"
expect "mapmatch: ground truth beyond the map's frames" "gt_beyond.csv:3.*outside" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --ground-truth "$T/gt_beyond.csv" -q
# A matcher option out of range names the field and the option that sets it.
expect "mapmatch: confidence threshold out of range" \
  "confidence_threshold = 1.5 must be in \[0, 1\) \(option --confidence-threshold\)" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --confidence-threshold 1.5 -q
# A parameter file weighting a channel the map lacks.
printf '{"format": "mpr-matcher-params", "version": 1, "weights": {"cnn/color": 1.0}}\n' \
  > "$T/params_cnn.json"
expect "mapmatch: parameter file names a channel the map lacks" \
  "params_cnn.json: weights name channel .cnn/color., which the map .*does not have" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --params "$T/params_cnn.json" -q
# ... with a --channels subset too (the map's other channels' weights are ignored, not this one).
expect "mapmatch: parameter file names a channel the map lacks, --channels subset" \
  "params_cnn.json: weights name channel .cnn/color., which the map .*does not have" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --params "$T/params_cnn.json" \
  --channels gist/color -q
# A streamed row whose image is the --output file (written when the stream ends): refused at
# that row, the image untouched.
cp "$T/img/f1.jpg" "$T/stream_out.jsonl"
cp "$T/img/f1.jpg" "$T/keep_f1.jpg"
printf 'frame_id,color\nq0,%s\nq1,%s\n' "$T/img/f0.jpg" "$T/stream_out.jsonl" > "$T/stream_rows.csv"
expect "mapmatch --stdin: a row's image is the output" \
  "stdin line 3 \(nothing was written\): --output .*stream_out.jsonl: is an input of this run" \
  sh -c '"$1" --map "$2" --stdin --output "$3" < "$4"' sh "$MM" "$T/good.h5" \
  "$T/stream_out.jsonl" "$T/stream_rows.csv"
cmp -s "$T/stream_out.jsonl" "$T/keep_f1.jpg" || { echo "FAIL [the streamed row's image was changed]" >&2; FAILED=$((FAILED + 1)); }
# Live output named .csv: refused before the map or the video is opened (neither exists).
expect "mapmatch --video: .csv output" "output .*live.csv: live results are JSON lines" \
  "$MM" --map "$T/no_such_map.h5" --video "$T/no_such_video.mp4" --output "$T/live.csv" -q
# Outputs are checked before any work: a missing folder, an output that is an input, a
# picture not named .png. Nothing is written and the inputs stay as they were.
cp "$T/good.h5" "$T/keep.h5"
expect "mapmatch: output folder missing" "output .*nodir/o.jsonl: the folder .*nodir does not exist" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --output "$T/nodir/o.jsonl" -q
expect "mapmatch: output is the map" "output .*good.h5: is an input of this run" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --output "$T/good.h5" -q
expect "mapmatch: picture is the query list" "plot .*good3.txt: is an input of this run" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --plot "$T/good3.txt" -q
cp "$T/img/f0.jpg" "$T/keep_f0.jpg"
expect "mapmatch: output is an image of the walk" "output .*img/f0.jpg: is an input of this run" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --output "$T/img/f0.jpg" -q
cmp -s "$T/img/f0.jpg" "$T/keep_f0.jpg" || { echo "FAIL [the walk's image was changed]" >&2; FAILED=$((FAILED + 1)); }
expect "mapmatch: picture not named .png" "plot .*pr.jpg: pictures are written as PNG" \
  "$MM" --map "$T/good.h5" --query "$T/good3.txt" --plot "$T/pr.jpg" -q
ROWS=$((ROWS + 1))
if cmp -s "$T/good.h5" "$T/keep.h5" && [ "$(wc -l < "$T/good3.txt")" -eq 3 ] &&
  [ ! -e "$T/pr.jpg" ] && [ ! -e "$T/nodir" ]; then
  echo "ok [mapmatch: refused outputs left the inputs as they were and wrote nothing]"
else
  echo "FAIL [mapmatch: a refused output changed an input or wrote a file]" >&2
  FAILED=$((FAILED + 1))
fi

# The map tools refuse, before any work, an output that would replace a file of the run: the
# image list, the traversal, the vocabulary, the fence, the signing key. Each stays as it was.
openssl genpkey -algorithm ed25519 -out "$T/key.pem" 2>/dev/null
cp "$T/good3.txt" "$T/keep3.txt"
cp "$T/key.pem" "$T/keep_key.pem"
expect "mapimport: output is the image list" "error: -o .*good3.txt: is an input of this run" \
  "$TOOLS/mapimport" --images "$T/good3.txt" -o "$T/good3.txt"
expect "mapbuild: output is the traversal" "error: -o .*good3.txt: is an input of this run" \
  "$TOOLS/mapbuild" --traversal "$T/good3.txt" -o "$T/good3.txt" --channels gist/color
expect "mapvocab: output is the traversal" "error: -o .*good3.txt: is an input of this run" \
  "$TOOLS/mapvocab" --traversal "$T/good3.txt" -o "$T/good3.txt"
expect "maptrim: output is the signing key" "error: -o .*key.pem: is an input of this run" \
  "$TOOLS/maptrim" "$T/good.h5" -o "$T/key.pem" --frames 0:2 --sign-key "$T/key.pem"
expect "mapmerge: output is the signing key" "error: -o .*key.pem: is an input of this run" \
  "$TOOLS/mapmerge" "$T/good.h5" "$T/keep.h5" -o "$T/key.pem" --prefix-ids --sign-key "$T/key.pem"
ROWS=$((ROWS + 1))
if cmp -s "$T/good3.txt" "$T/keep3.txt" && cmp -s "$T/key.pem" "$T/keep_key.pem"; then
  echo "ok [refused outputs left the list and the key as they were]"
else
  echo "FAIL [a refused output replaced the list or the key]" >&2
  FAILED=$((FAILED + 1))
fi

# Text that is not UTF-8: an image named in Latin-1 is refused at import, naming the line (the
# map stores UTF-8, and the device's JSON would fail on it later); a live query row whose id is
# Latin-1 is answered, its id's bad bytes replaced, and the stream goes on.
cp "$T/img/f0.jpg" "$T/img/$(printf 'caf\xe9').jpg"
printf '%s\n' "$T/img/f0.jpg" "$T/img/$(printf 'caf\xe9').jpg" > "$T/latin1.txt"
expect "mapimport: a Latin-1 file name" "latin1.txt:2: the frame id is not UTF-8 text" \
  "$TOOLS/mapimport" --images "$T/latin1.txt" -o "$T/latin1.csv"
printf 'frame_id,color\nok1,%s\n%s,%s\nok2,%s\n' "$T/img/f0.jpg" "$(printf 'caf\xe9')" \
  "$T/img/f0.jpg" "$T/img/f0.jpg" | "$MM" --map "$T/good.h5" --stdin -q > "$T/latin1.jsonl" \
  2>"$T/err.txt" || true
ROWS=$((ROWS + 1))
if [ "$(wc -l < "$T/latin1.jsonl")" -eq 3 ] &&
  $PY -c "import json,sys; r=[json.loads(l) for l in open('$T/latin1.jsonl')]; assert r[1]['query_id']=='caf\ufffd' and r[2]['query_id']=='ok2', r"; then
  echo "ok [mapmatch --stdin: a Latin-1 query id is answered and the stream goes on]"
else
  echo "FAIL [mapmatch --stdin: a Latin-1 query id: $(head -c 300 "$T/err.txt")]" >&2
  FAILED=$((FAILED + 1))
fi
# A manifest re-saved with a byte-order mark before its comment line still reads.
printf '\xef\xbb\xbf# re-saved by an editor\nframe_id,color\na,%s\nb,%s\n' "$T/img/f0.jpg" \
  "$T/img/f0.jpg" > "$T/bom.csv"
ROWS=$((ROWS + 1))
if "$TOOLS/mapimport" --traversal "$T/bom.csv" -o "$T/bom_out.csv" >/dev/null 2>"$T/err.txt"; then
  echo "ok [a manifest with a byte-order mark reads]"
else
  echo "FAIL [a manifest with a byte-order mark: $(head -c 300 "$T/err.txt")]" >&2
  FAILED=$((FAILED + 1))
fi

# Results that cannot be written to standard output (a full disk) are a failure, not success.
expect "mapinfo --json: standard output full" "writing to standard output failed" \
  sh -c '"$0" "$1" --json > /dev/full' "$TOOLS/mapinfo" "$T/good.h5"
expect "mapmatch: standard output full" "writing to standard output failed" \
  sh -c '"$0" --map "$1" --query "$2" -q > /dev/full' "$MM" "$T/good.h5" "$T/good3.txt"

# A disk that fills while a map is written (here: a file size limit, with SIGXFSZ ignored so
# that the write fails as on a full disk): exit 1 with HDF5's reason, the old output kept and
# no temporary file left (HDF5 used to crash at exit on the file whose close had failed).
cp "$T/good.h5" "$T/full_out.h5"
expect "maptrim: the disk fills" "File too large" \
  sh -c 'trap "" XFSZ; ulimit -f 8; exec "$0" "$1" -o "$2" --frames 0:2' "$TOOLS/maptrim" \
  "$T/keep.h5" "$T/full_out.h5"
expect "mapbuild: the disk fills" "File too large" \
  sh -c 'trap "" XFSZ; ulimit -f 8; exec "$0" --traversal "$1" -o "$2" --channels gist/color' \
  "$TOOLS/mapbuild" "$T/good3.txt" "$T/full_out.h5"
ROWS=$((ROWS + 1))
if cmp -s "$T/full_out.h5" "$T/good.h5" && ! ls -a "$T" | grep -q '^\.full_out\.h5\.tmp'; then
  echo "ok [a failed write kept the old output and left no temporary file]"
else
  echo "FAIL [a failed write changed the output or left a temporary file]" >&2
  FAILED=$((FAILED + 1))
fi

echo "$ROWS rows, $FAILED failed"
[ "$FAILED" -eq 0 ]
