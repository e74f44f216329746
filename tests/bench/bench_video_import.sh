#!/usr/bin/env bash
# Video import speed: mapimport --video on a DERIVED 1080p H.264 video at 30 fps, one kept
# frame per second, pinned to one core (taskset -c 0), twice: decoding every frame (the exact
# frame at each second) and with --keyframes (the keyframe nearest each second, exact frames
# where none is within half a second). The video is made from real Gardens Point stills
# (day_left then day_right, 960x540) upscaled to 1920x1080 (bicubic), each still held for HOLD
# frames (make_test_video, libx264 through OpenCV; LIMIT > 0 uses only the first LIMIT stills);
# the GNSS log is a window of a real track (fenix 2 run) written as NMEA. Prints CPU and wall
# time and the speed relative to real time (video seconds per CPU second, and per wall second).
#   bench_video_import.sh TOOLS_DIR MAKE_TEST_VIDEO [HOLD=3] [WORK_DIR] [LIMIT=0]
set -euo pipefail
TOOLS=$1
MKVIDEO=$2
HOLD=${3:-3}
SRC=$(cd "$(dirname "$0")/../.." && pwd)
DATA=${MPR_DATASETS_DIR:-$SRC/../shared/datasets}
W=${4:-$(mktemp -d)}
LIMIT=${5:-0}
mkdir -p "$W"
GP="$DATA/gardens_point"
TRACK="$DATA/gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv"
VIDEO="$W/hd_hold$HOLD.mp4"
if [ "$LIMIT" -gt 0 ]; then VIDEO="$W/hd_hold${HOLD}_first$LIMIT.mp4"; fi
if [ ! -s "$VIDEO" ]; then
  { sed "s|^|$GP/|" "$GP/day_left.txt"; sed "s|^|$GP/|" "$GP/day_right.txt"; } >"$W/both.txt"
  "$MKVIDEO" --list "$W/both.txt" -o "$VIDEO" --fps 30 --hold "$HOLD" --size 1920x1080 \
    --fourcc avc1 --limit "$LIMIT"
fi
# A log window longer than any video made here (400 stills x 15 frames / 30 fps = 200 s).
/usr/bin/python3 "$SRC/tests/tools/track_to_log.py" "$TRACK" 600 260 "$W/log.gpx" "$W/log.nmea" \
  >/dev/null
run() {  # run LABEL [mapimport args...]
  local label=$1
  shift
  rm -rf "$W/frames"
  echo "== $label"
  /usr/bin/time -f "%U %S %e %M" -o "$W/time.txt" taskset -c 0 "$TOOLS/mapimport" \
    --video "$VIDEO" --gnss-log "$W/log.nmea" --video-start-utc 2015-08-15T14:55:08Z \
    --every-s 1 --frames-dir "$W/frames" -o "$W/out.csv" --json "$@" >"$W/out.json"
  read -r USER SYS WALL RSS <"$W/time.txt"
  /usr/bin/python3 - "$USER" "$SYS" "$WALL" "$RSS" "$HOLD" "$W/out.json" <<'PY'
import json, sys
user, sys_, wall, rss, hold = map(float, sys.argv[1:6])
j = json.load(open(sys.argv[6]))
v = j["video"]
dur = v["video_frames"] / v["fps"]
cpu = user + sys_
print("video: %.1f s, %d frames of %dx%d H.264 at %g fps (stills held %d frames each); "
      "%d frames kept" % (dur, v["video_frames"], v["width"], v["height"], v["fps"], hold, v["kept"]))
print("frames chosen at: %s; %d decoded%s" % (v["frame_choice"], v["decoded"],
      " (%d keyframes in the video, %d marks without one within 0.5 s)" % (v["keyframes"], v["exact_marks"])
      if v["frame_choice"] == "keyframes" else ""))
for w in j["warnings"]:
    print("warning:", w)
print("cpu %.2f s (user %.2f + sys %.2f), wall %.2f s, peak RSS %.0f MB" % (cpu, user, sys_, wall, rss / 1024))
print("speed: %.1fx real time per CPU second, %.1fx per wall second" % (dur / cpu, dur / wall))
PY
}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
run "every frame decoded (exact frame at each second)"
run "--keyframes" --keyframes
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
