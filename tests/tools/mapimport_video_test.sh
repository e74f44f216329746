#!/usr/bin/env bash
# mapimport --video end to end. DERIVED data, labelled as such: the videos are made from the
# real Gardens Point stills (each still held for 5 frames at 10 fps, make_test_video), and a
# window of a real GNSS track (Garmin fenix 2 run, gnss_tracks/) chosen with a seed is written
# as GPX and as NMEA (track_to_log.py) and laid along both videos by time. Both videos are
# imported, through GPX and through NMEA (same fixes), a map is built from the left video and
# the right video is matched against it (ground truth: same index).
# Also: --keyframes, --every-m against the track's length, the MP4 creation time as the default start,
# a glitch point in the log (skipped, warned about), the options' usage errors, and Matroska
# files whose duration runs past the video or that are cut short (a warning, not an error).
#   mapimport_video_test.sh TOOLS_DIR MAKE_TEST_VIDEO
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
MKVIDEO=$2
SRC=${MPR_SOURCE_DIR:-$(cd "$(dirname "$0")/../.." && pwd)}
MI="$TOOLS/mapimport"
T=$TMP

"$MI" --help >"$T/help"
for opt in --video --gnss-log --gnss-format --video-start-utc --time-offset-s --every-s \
           --every-m --keyframes --keyframe-tolerance-s --frames-dir --max-gap-s \
           --skip-bad-frames --derived-note; do
  grep -q -- "$opt" "$T/help" || fail "--help lacks $opt"
done
expect_fail 1 "--video needs --gnss-log" "$MI" --video x.mp4 --every-s 1 --frames-dir "$T/f" -o "$T/x.csv"
expect_fail 1 "needs one of --every-s S or --every-m M" "$MI" --video x.mp4 --gnss-log g.gpx \
  --frames-dir "$T/f" -o "$T/x.csv"
expect_fail 108 "excludes" "$MI" --video x.mp4 --gnss-log g.gpx --every-s 1 --every-m 2 \
  --frames-dir "$T/f" -o "$T/x.csv"
expect_fail 1 "is not an ISO 8601 time" "$MI" --video x.mp4 --gnss-log g.gpx --every-s 1 \
  --frames-dir "$T/f" --video-start-utc yesterday -o "$T/x.csv"

need_dataset "$DATA/gardens_point/day_left.txt" \
  "$DATA/gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv"
GP="$DATA/gardens_point"
TRACK="$DATA/gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv"
sed "s|^|$GP/|" "$GP/day_left.txt" >"$T/left.txt"
sed "s|^|$GP/|" "$GP/day_right.txt" >"$T/right.txt"
"$MKVIDEO" --list "$T/left.txt" -o "$T/left.mp4" --fps 10 --hold 5 >/dev/null
"$MKVIDEO" --list "$T/right.txt" -o "$T/right.mp4" --fps 10 --hold 5 >/dev/null

# A seeded window of the real track: start = seeded whole second, 110 s long (the videos are
# 100 s). The video starts 3 s into the window.
SEED=11
read -r START VSTART < <("$PY" - "$TRACK" "$SEED" <<'EOF'
import csv, datetime, random, sys
rows = list(csv.DictReader(open(sys.argv[1])))
t0, t1 = float(rows[0]["utc_unix_s"]), float(rows[-1]["utc_unix_s"])
start = random.Random(int(sys.argv[2])).randrange(0, int(t1 - t0 - 120))
v = datetime.datetime.fromtimestamp(t0 + start + 3, datetime.timezone.utc)
print(start, v.strftime("%Y-%m-%dT%H:%M:%SZ"))
EOF
)
"$PY" "$SRC/tests/tools/track_to_log.py" "$TRACK" "$START" 110 "$T/walk.gpx" "$T/walk.nmea" >/dev/null
NOTE="video made from gardens_point stills (5 frames each at 10 fps); gnss: fenix2 track window from +${START} s (seed $SEED) laid along it by time"

import_video() {  # import_video VIDEO LOG OUT.csv FRAMES_DIR [args...]
  local video=$1 log=$2 out=$3 frames=$4
  shift 4
  "$MI" --video "$video" --gnss-log "$log" --video-start-utc "$VSTART" --every-s 0.5 \
    --frames-dir "$frames" --derived-note "$NOTE" -o "$out" --json "$@"
}
import_video "$T/left.mp4" "$T/walk.gpx" "$T/left_gpx.csv" "$T/frames_gpx" >"$T/left_gpx.json"
import_video "$T/left.mp4" "$T/walk.nmea" "$T/left_nmea.csv" "$T/frames_nmea" >"$T/left_nmea.json"
import_video "$T/right.mp4" "$T/walk.gpx" "$T/right.csv" "$T/frames_right" >"$T/right.json"
grep -q "^# derived: video made from gardens_point stills" "$T/left_gpx.csv" || fail "derived label"

"$PY" - "$T" "$TRACK" <<'EOF'
import bisect, csv, json, os, sys
T, track = sys.argv[1], sys.argv[2]
j = json.load(open(f"{T}/left_gpx.json"))
v = j["video"]
assert v["decoded"] == 1000 and v["kept"] == 200 and v["with_fix"] == 200, v
assert (v["width"], v["height"], v["fps"]) == (960, 540, 10.0), v
assert j["frames"] == 200 and j["fixes"] == 200, j
assert json.load(open(f"{T}/left_nmea.json"))["video"]["log_format"] == "nmea"

def rows(p):
    return list(csv.DictReader(l for l in open(p) if not l.startswith("#")))
g, n, r = rows(f"{T}/left_gpx.csv"), rows(f"{T}/left_nmea.csv"), rows(f"{T}/right.csv")
assert len(g) == len(n) == len(r) == 200
# Frame k is at 0.5 k s (one per held still), named by its time, written under the frames dir.
for k, row in enumerate(g):
    assert row["frame_id"] == "left_%09d.jpg" % (500 * k), row
    assert os.path.isfile(os.path.join(T, row["color"])), row
# Independent check of the time interpolation against the real track.
tr = list(csv.DictReader(open(track)))
ts = [float(x["utc_unix_s"]) for x in tr]
t_first = float(g[0]["timestamp_s"])
for k, (a, b, c) in enumerate(zip(g, n, r)):
    t = float(a["timestamp_s"])
    assert abs(t - (t_first + 0.5 * k)) < 1e-6, (k, t)
    i = bisect.bisect_right(ts, t) - 1
    u = 0.0 if ts[i] == t else (t - ts[i]) / (ts[i + 1] - ts[i])
    for key, col in (("lat_deg", "lat"), ("lon_deg", "lon")):
        want = float(tr[i][col]) + u * (float(tr[i + 1][col]) - float(tr[i][col])) if u else float(tr[i][col])
        assert abs(float(a[key]) - want) < 1e-9, (k, key, a[key], want)
        # NMEA carries 6 decimals of minutes (1.7e-8 deg).
        assert abs(float(b[key]) - float(a[key])) < 2e-8, (k, key, a[key], b[key])
        assert a[key] == c[key], (k, key)  # both videos share the track by time
    assert b["accuracy_m"] == "5", b  # NMEA HDOP 1.0 * 5 m; GPX without hdop has none
    assert "accuracy_m" not in a
print("video import checks passed")
EOF

# Map from the left video, the right video matched against it.
"$TOOLS/mapbuild" --traversal "$T/left_gpx.csv" -o "$T/map.h5" --channels gist/color,ldb/color \
  --quiet
"$TOOLS/mapinfo" "$T/map.h5" --json >"$T/info.json"
"$TOOLS/mapmatch" --map "$T/map.h5" --query "$T/right.csv" --ground-truth "$GP/gt_same_index.csv" \
  --tolerance 5 --json -q >"$T/eval.json"
"$PY" - "$T/info.json" "$T/eval.json" <<'EOF'
import json, sys
info, e = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
assert info["frames"] == 200, info["frames"]
assert "derived: video made from gardens_point stills" in json.dumps(info), "provenance label"
assert e["num_queries"] == 200, e
# GNSS-gated GIST+LDB, left vs right of the path: well above chance (about 1 in 20 for +-5).
assert e["precision"] > 0.7 and e["recall"] > 0.5, e
print("match: precision %.3f recall %.3f" % (e["precision"], e["recall"]))
EOF

# --every-m: one frame per 10 m walked along the real track.
"$MI" --video "$T/left.mp4" --gnss-log "$T/walk.gpx" --video-start-utc "$VSTART" --every-m 10 \
  --frames-dir "$T/frames_m" -o "$T/left_m.csv" --json >"$T/left_m.json"
"$PY" - "$T/left_m.csv" "$T/left_gpx.csv" <<'EOF'
import csv, math, sys
def rows(p):
    return list(csv.DictReader(l for l in open(p) if not l.startswith("#")))
m, every = rows(sys.argv[1]), rows(sys.argv[2])
def dist(a, b):
    la = math.radians((float(a["lat_deg"]) + float(b["lat_deg"])) / 2)
    dy = (float(b["lat_deg"]) - float(a["lat_deg"])) * 111132.0
    dx = (float(b["lon_deg"]) - float(a["lon_deg"])) * 111320.0 * math.cos(la)
    return math.hypot(dx, dy)
length = sum(dist(a, b) for a, b in zip(every, every[1:]))  # path at 0.5 s steps
assert abs(len(m) - (1 + length // 10)) <= 2, (len(m), length)
steps = [dist(a, b) for a, b in zip(m, m[1:])]
assert min(steps) > 8.0, min(steps)  # never closer than M (minus the chord of a bend)
print("every-m: %d frames over %.0f m" % (len(m), length))
EOF

# --keyframes: the keyframe nearest each 2 s mark (the mp4v video has one every 1.2 s), at
# the frame's own time, with the fix interpolated there; only keyframes are decoded.
expect_fail 107 "requires --every-s" "$MI" --video x.mp4 --gnss-log g.gpx --every-m 5 --keyframes \
  --frames-dir "$T/f" -o "$T/x.csv"
expect_fail 1 "keyframe_tolerance_s: 1.5 is outside" "$MI" --video "$T/left.mp4" \
  --gnss-log "$T/walk.gpx" --video-start-utc "$VSTART" --every-s 2 --keyframes \
  --keyframe-tolerance-s 1.5 --frames-dir "$T/f" -o "$T/x.csv"
"$MI" --video "$T/left.mp4" --gnss-log "$T/walk.gpx" --video-start-utc "$VSTART" --every-s 2 \
  --keyframes --frames-dir "$T/frames_key" -o "$T/left_key.csv" --json >"$T/left_key.json"
"$PY" - "$T/left_key.json" "$T/left_key.csv" "$TRACK" <<'EOF'
import bisect, csv, json, sys
v = json.load(open(sys.argv[1]))["video"]
assert v["frame_choice"] == "keyframes" and v["video_frames"] == 1000, v
assert v["kept"] == 50 and v["decoded"] < 200 and v["exact_marks"] == 0, v
rows = list(csv.DictReader(l for l in open(sys.argv[2]) if not l.startswith("#")))
tr = list(csv.DictReader(open(sys.argv[3])))
ts = [float(x["utc_unix_s"]) for x in tr]
t0 = float(rows[0]["timestamp_s"])
for k, r in enumerate(rows):
    rel = float(r["timestamp_s"]) - t0
    assert abs(rel * 10 - round(rel * 10)) < 1e-5, (k, rel)  # a frame of the 10 fps video
    assert abs(rel - 2 * k) <= 1.0 + 1e-6, (k, rel)           # within S/2 of its mark
    t = float(r["timestamp_s"])
    i = bisect.bisect_right(ts, t) - 1
    u = (t - ts[i]) / (ts[i + 1] - ts[i])
    want = float(tr[i]["lat"]) + u * (float(tr[i + 1]["lat"]) - float(tr[i]["lat"]))
    assert abs(float(r["lat_deg"]) - want) < 1e-9, (k, r["lat_deg"], want)
print("keyframes: %d frames from %d decoded" % (v["kept"], v["decoded"]))
EOF

# The container's creation time as the start: an OpenCV-written MP4 has none (an error that
# says what to give); with the mvhd creation time set, it is used.
expect_fail 1 "creation time is not set .*give the UTC time of the first frame" \
  "$MI" --video "$T/left.mp4" --gnss-log "$T/walk.gpx" --every-s 5 --frames-dir "$T/f0" -o "$T/x.csv"
[[ ! -e "$T/x.csv" && ! -e "$T/f0" ]] || fail "output written on error"
cp "$T/left.mp4" "$T/created.mp4"
"$PY" - "$T/created.mp4" "$VSTART" <<'EOF'
import calendar, struct, sys, time
p, start = sys.argv[1], sys.argv[2]
b = bytearray(open(p, "rb").read())
i = b.find(b"mvhd")
assert i > 0 and b[i + 4] == 0, "mvhd version 0 expected"
secs = calendar.timegm(time.strptime(start, "%Y-%m-%dT%H:%M:%SZ")) + 2082844800
b[i + 8:i + 12] = struct.pack(">I", secs)
open(p, "wb").write(bytes(b))
EOF
"$MI" --video "$T/created.mp4" --gnss-log "$T/walk.gpx" --every-s 0.5 --frames-dir "$T/frames_c" \
  -o "$T/created.csv" --json >"$T/created.json"
"$PY" - "$T/created.json" "$VSTART" <<'EOF'
import json, sys
v = json.load(open(sys.argv[1]))["video"]
assert v["start_from"] == "container creation time", v
assert v["start_utc"] == sys.argv[2].replace("Z", ".000Z"), v
EOF
cmp <(grep -v '^#' "$T/created.csv" | cut -d, -f2,4,5) <(grep -v '^#' "$T/left_gpx.csv" | cut -d, -f2,4,5) \
  || fail "container start differs from the same --video-start-utc"

# --time-offset-s shifts every frame; the fixes follow.
"$MI" --video "$T/left.mp4" --gnss-log "$T/walk.gpx" --video-start-utc "$VSTART" --every-s 10 \
  --time-offset-s 2.5 --frames-dir "$T/frames_o" -o "$T/offset.csv" >/dev/null
"$PY" - "$T/offset.csv" "$T/left_gpx.csv" <<'EOF'
import csv, sys
def rows(p):
    return list(csv.DictReader(l for l in open(p) if not l.startswith("#")))
o, base = rows(sys.argv[1]), {r["timestamp_s"]: r for r in rows(sys.argv[2])}
assert len(o) == 10, len(o)
for r in o:
    assert r["timestamp_s"] in base, r  # shifted by 2.5 s = 5 frames of the 0.5 s import
    assert r["lat_deg"] == base[r["timestamp_s"]]["lat_deg"], r
EOF
# One glitch point (half a degree off, 55 km: a multipath or relock jump) in the GPX: skipped
# and warned about, every frame's fix stays on the walk (within a few metres of the clean
# log's: interpolated across the gap).
"$PY" - "$T/walk.gpx" "$T/glitch.gpx" <<'EOF'
import re, sys
text = open(sys.argv[1]).read()
pts = [m.start() for m in re.finditer("<trkpt ", text)]
k = pts[len(pts) // 2]
end = text.index(">", k)
lat, lon = (float(x) for x in re.findall(r'(?:lat|lon)="([-0-9.]+)"', text[k:end]))
open(sys.argv[2], "w").write(text[:k] + f'<trkpt lat="{lat + 0.5:.7f}" lon="{lon:.7f}"' + text[end:])
EOF
"$MI" --video "$T/left.mp4" --gnss-log "$T/glitch.gpx" --video-start-utc "$VSTART" --every-s 10 \
  --frames-dir "$T/frames_g" -o "$T/glitch.csv" >/dev/null 2>"$T/glitch.err"
grep -Eq "glitch.gpx: point at .* \([-0-9.]+, [-0-9.]+\) would need [0-9]+ m/s, more than max_speed_mps 150: a glitch, skipped" \
  "$T/glitch.err" || { cat "$T/glitch.err"; fail "glitch warning"; }
"$PY" - "$T/glitch.csv" "$T/left_gpx.csv" <<'EOF'
import csv, math, sys
def rows(p):
    return list(csv.DictReader(l for l in open(p) if not l.startswith("#")))
g, base = rows(sys.argv[1]), {r["timestamp_s"]: r for r in rows(sys.argv[2])}
assert len(g) == 10, len(g)
for r in g:
    b = base[r["timestamp_s"]]
    dn = (float(r["lat_deg"]) - float(b["lat_deg"])) * 111e3
    de = (float(r["lon_deg"]) - float(b["lon_deg"])) * 111e3 * math.cos(math.radians(float(b["lat_deg"])))
    assert math.hypot(dn, de) < 10, (r, b)
EOF
expect_fail 105 "max-speed-mps" "$MI" --video "$T/left.mp4" --gnss-log "$T/glitch.gpx" \
  --every-s 10 --frames-dir "$T/frames_g" -o "$T/x.csv" --max-speed-mps 0
# Matroska lists a duration, no frame count (OpenCV's count is duration x fps), and the duration
# is the container's: audio past the last video frame makes it longer. Such a file (here the
# Duration element raised by 3 s) is imported with a warning, not refused as truncated; a
# Matroska file cut short is too. MP4 and AVI state their counts: a short read stays an error
# (bad_input_test.sh).
head -40 "$T/left.txt" >"$T/left40.txt"
"$MKVIDEO" --list "$T/left40.txt" -o "$T/short.mkv" --fps 10 --size 320x180 --fourcc MJPG >/dev/null
"$PY" - "$T/short.mkv" "$T/longer.mkv" <<'EOF'
import struct, sys
d = bytearray(open(sys.argv[1], "rb").read())
i = d.find(b"\x44\x89\x88")  # Segment Info Duration, an 8-byte float in milliseconds
assert i > 0 and struct.unpack(">d", d[i + 3:i + 11])[0] == 4000.0, i
d[i + 3:i + 11] = struct.pack(">d", 7000.0)
open(sys.argv[2], "wb").write(d)
EOF
head -c $(($(stat -c %s "$T/short.mkv") / 2)) "$T/short.mkv" >"$T/cut.mkv"
for v in short longer cut; do
  "$MI" --video "$T/$v.mkv" --gnss-log "$T/walk.gpx" --video-start-utc "$VSTART" --every-s 0.5 \
    --frames-dir "$T/frames_$v" -o "$T/$v.csv" --json >"$T/$v.json" 2>"$T/$v.err" ||
    { cat "$T/$v.err"; fail "Matroska video $v refused"; }
done
"$PY" - "$T" <<'EOF'
import json, sys
T = sys.argv[1]
short, longer, cut = (json.load(open(f"{T}/{v}.json")) for v in ("short", "longer", "cut"))
assert short["video"]["decoded"] == 40 and short["frames"] == 8 and not short["warnings"], short
assert short["video"]["container_frames_exact"] is False, short["video"]
assert longer["video"]["container_frames"] == 70 and longer["frames"] == 8, longer["video"]
assert not longer["video"]["truncated"], longer["video"]
w = longer["warnings"]
assert len(w) == 1 and "lists no frame count" in w[0] and "7 s, about 70 frames" in w[0], w
assert 0 < cut["frames"] < 8 and "lists no frame count" in cut["warnings"][0], cut
assert json.load(open(f"{T}/left_gpx.json"))["video"]["container_frames_exact"] is True
EOF
grep -q "lists no frame count" "$T/longer.err" || fail "Matroska warning not printed"
echo "mapimport video tests passed"
