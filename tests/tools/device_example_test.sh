#!/usr/bin/env bash
# examples/device against an installed tree: install the build into a temporary prefix,
# configure and build the example with find_package(mpr) (it links only mpr::match_matcher),
# run it on a video made from the real Nordland summer frames (derived: enlarged to 640x480 and
# re-encoded as MJPG) against the map of those frames, and check its answers. The example
# matches ungated (no GNSS), so this checks the embedding, not accuracy across seasons (that is
# mapmatch_test.sh's, with GNSS gating).
# $1 = tools dir, $2 = make_match_test_map, $3 = make_test_video.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
MAKE_MAP=$2
MAKE_VIDEO=$3
BUILD=$(cd "$TOOLS/.." && pwd)
SRC="${MPR_SOURCE_DIR:?}"
EX="$SRC/examples/nordland"
T=$TMP
cmake --install "$BUILD" --prefix "$T/prefix" >"$T/install.log"
cmake -S "$SRC/examples/device" -B "$T/build" -DCMAKE_PREFIX_PATH="$T/prefix" \
  -DCMAKE_BUILD_TYPE=Release >"$T/configure.log" || { cat "$T/configure.log"; exit 1; }
cmake --build "$T/build" >"$T/build.log" || { cat "$T/build.log"; exit 1; }
APP="$T/build/device_match"
# Only the matcher target (and what it depends on) is linked: no writer, DNN, eval, tune.
grep -q "mpr::match_matcher" "$SRC/examples/device/CMakeLists.txt" || fail "example target"
for lib in libmpr_map_writer libmpr_match_cnn libmpr_match_eval libmpr_match_tune; do
  ! grep -q "$lib" "$T/build/CMakeFiles/device_match.dir/link.txt" || fail "links $lib"
done
[ "$(wc -l <"$SRC/examples/device/device_match.cc")" -le 100 ] || fail "example over 100 lines"

"$MAKE_MAP" "$T/summer.h5" "$EX/summer.txt" "$EX/gps_summer.csv" 64 32 500 gist/color ldb/color
"$MAKE_VIDEO" --list "$EX/summer.txt" -o "$T/video.avi" --fps 10 --size 640x480 --fourcc MJPG
"$APP" "$T/summer.h5" "$T/video.avi" >"$T/out.txt" 2>"$T/err.txt"
grep -q "240 frames read, 240 processed" "$T/err.txt" || { cat "$T/err.txt"; fail "summary"; }
"$PY" - "$T/out.txt" "$EX/summer.txt" <<'PYEOF'
import sys
rows = [l.split() for l in open(sys.argv[1])]
assert len(rows) == 240, len(rows)
ts = [float(r[0]) for r in rows]
assert all(abs(t - i / 10) < 1e-3 for i, t in enumerate(ts)), ts[:5]  # 10 fps video time
assert all(r[1] in ("matched", "not_in_map", "no_candidates") for r in rows)
matched = [(i, int(r[2])) for i, r in enumerate(rows) if r[1] == "matched"]
# Video frame i is map frame i after resizing and MJPG coding: nearly every reported place
# is right within the paper's 5 frames (the first 17 summer frames are blank: no texture).
good = sum(abs(i - j) <= 5 for i, j in matched)
assert len(matched) > 200 and good > 0.9 * len(matched), (len(matched), good)
# Positions come from the map (frames without a fix print nan).
assert sum("nan" not in r[4] for r in rows if r[1] == "matched") > 150
PYEOF
# One frame per 2 s of video time: 12 of the 240 (24 s at 10 fps).
"$APP" "$T/summer.h5" "$T/video.avi" 2 >"$T/out2.txt" 2>/dev/null
[ "$(wc -l <"$T/out2.txt")" -eq 12 ] || fail "every 2 s: $(wc -l <"$T/out2.txt") lines"
# Bad input: an absent camera, a missing video, a missing map.
# OpenCV's camera backend leaks a few bytes when a device cannot be opened (inside a
# plugin it loads; not memory of ours): leak checking is off for this one command only.
expect_fail 1 "camera 97 cannot be opened" \
  env ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0" "$APP" "$T/summer.h5" 97
# OpenCV's video backends leak a few bytes probing a file that does not exist.
expect_fail 1 "nope.avi: cannot be opened as a video" \
  env ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0" "$APP" "$T/summer.h5" "$T/nope.avi"
expect_fail 1 "nothere.h5: no such file" "$APP" "$T/nothere.h5" "$T/video.avi"
echo "device example test passed"
