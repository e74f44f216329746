#!/usr/bin/env bash
# Device latency and memory of mapmatch's live path: frame in -> position out, per frame, at
# 640x480 on one core (taskset -c 0) with the default channels, over one hour of video time;
# RSS sampled every 2 s; then the live policy's drop count with the file played as a camera.
# Data: a map built by mapbuild (default channels) from Gardens Point day_left; the query video
# is derived from day_right (real frames enlarged to 640x480, MJPG, each image held 36 frames at
# 2 fps: 200 images x 36 = 7200 frames = 1 h of video time).
#   tests/bench/live_bench.sh BUILD_DIR DATASETS_DIR WORK_DIR
set -euo pipefail
B=$1; DS=$2/gardens_point; W=$3
mkdir -p "$W"
[ -f "$W/map.h5" ] || "$B/tools/mapbuild" --traversal "$DS/day_left.txt" -o "$W/map.h5" -q
[ -f "$W/hour.avi" ] || "$B/tests/tools/make_test_video" --list "$DS/day_right.txt" -o "$W/hour.avi" \
  --fps 2 --hold 36 --size 640x480 --fourcc MJPG
"$B/tools/mapinfo" "$W/map.h5" | grep -E "^channels|^  [a-z]+/"
taskset -c 0 "$B/tools/mapmatch" --map "$W/map.h5" --video "$W/hour.avi" --output "$W/hour.jsonl" \
  >/dev/null 2>"$W/hour.err" &
PID=$!
: >"$W/rss.txt"
while kill -0 $PID 2>/dev/null; do
  awk '/VmRSS/ {print $2}' /proc/$PID/status >>"$W/rss.txt" 2>/dev/null || true
  sleep 2
done
wait $PID
/usr/bin/python3 - "$W/hour.jsonl" "$W/rss.txt" <<'PYEOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
lat = sorted((r["extraction_us"] + r["matching_us"]) / 1000 for r in rows)
q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))]
print("frames %d (video time %.0f s); frame -> position ms: p50 %.2f p99 %.2f max %.2f" %
      (len(rows), rows[-1]["frame_time_s"], q(0.5), q(0.99), lat[-1]))
rss = [int(x) for x in open(sys.argv[2]) if x.strip()]
n = len(rss)
print("RSS KiB: first sample %d, after 10%% %d, after 50%% %d, last %d, max %d (%d samples)" %
      (rss[0], rss[n // 10], rss[n // 2], rss[-1], max(rss), n))
PYEOF
# The live policy when the source is faster than the matcher: the hour file played as a camera
# at 30 fps (each image held 9 frames: 1800 frames, 1 min), one core.
"$B/tests/tools/make_test_video" --list "$DS/day_right.txt" -o "$W/cam30.avi" --fps 30 --hold 9 \
  --size 640x480 --fourcc MJPG --limit 200 >/dev/null
taskset -c 0 "$B/tools/mapmatch" --map "$W/map.h5" --video "$W/cam30.avi" --realtime \
  >"$W/cam30.jsonl" 2>"$W/cam30.err"
tail -1 "$W/cam30.err"
