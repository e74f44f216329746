#!/usr/bin/env bash
# mapmatch live input: --video (every kept frame, --every-s), --realtime (newest-frame policy,
# drops counted), --gnss-nmea (a file replayed in real time, stdin, garbage lines), --gpsd with a
# real gpsd (gpsfake on 127.0.0.1 replaying the real 4Seasons NMEA log), gpsd absent and gpsd
# going away (matching goes on ungated and says so), an absent camera, a truncated video and a
# source that stalls.
# Videos are derived (real Nordland summer frames enlarged to 640x480, MJPG). The NMEA log laid
# along the map's route is derived from the map's own real GPS (one epoch per video frame).
# $1 = tools dir, $2 = make_match_test_map, $3 = make_test_video.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
MAKE_MAP=$2
MAKE_VIDEO=$3
EX="${MPR_SOURCE_DIR:?}/examples/nordland"
T=$TMP
M="$TOOLS/mapmatch"
NMEA_REAL="$DATA/gnss_tracks/4seasons_2020-10-07_14-47-51/septentrio.nmea"
export PATH="$PATH:/usr/sbin"  # gpsfake starts /usr/sbin/gpsd

"$M" --help >"$TMP/help.txt" && grep -q -- "--gpsd" "$TMP/help.txt" || fail "--help"
"$MAKE_MAP" "$T/m.h5" "$EX/summer.txt" "$EX/gps_summer.csv" 64 32 500 gist/color ldb/color
"$MAKE_VIDEO" --list "$EX/summer.txt" -o "$T/v.avi" --fps 10 --size 640x480 --fourcc MJPG >/dev/null
# Shorter walks for the fix-source cases, played in real time: 4 s and 8 s.
"$MAKE_VIDEO" --list "$EX/summer.txt" -o "$T/short.avi" --fps 10 --size 640x480 --fourcc MJPG \
  --limit 40 >/dev/null
"$MAKE_VIDEO" --list "$EX/summer.txt" -o "$T/mid.avi" --fps 10 --size 640x480 --fourcc MJPG \
  --limit 80 >/dev/null
# check FILE.jsonl PYTHON: rows = the JSON lines.
check() { "$PY" -c "import json, sys; rows = [json.loads(l) for l in open('$1')]; $2"; }

# 1. A file: every frame, in order, with its video time; nothing dropped; no fix source.
"$M" --map "$T/m.h5" --video "$T/v.avi" --output "$T/o.jsonl" >"$T/stdout.jsonl" 2>"$T/err"
cmp -s "$T/o.jsonl" "$T/stdout.jsonl" || fail "--output differs from stdout"
grep -q "v.avi: 240 frames processed, 0 dropped" "$T/err" || { cat "$T/err"; fail "summary"; }
check "$T/o.jsonl" '
assert len(rows) == 240
assert [r["video_frame_index"] for r in rows] == list(range(240))
assert all(abs(r["frame_time_s"] - i / 10) < 1e-6 for i, r in enumerate(rows))
assert all(r["dropped_frames"] == 0 and r["fix"] == "none" and not r["gated"] for r in rows)
for k in ("status", "best_frame", "score", "lat_deg", "query_index", "channels"): assert k in rows[0], k
good = sum(r["status"] == "matched" and abs(r["video_frame_index"] - r["best_frame"]) <= 5 for r in rows)
assert good > 200, good  # the video shows the map frames (re-encoded)'
# --every-s 2: one frame per 2 s of video time.
"$M" --map "$T/m.h5" --video "$T/v.avi" --every-s 2 -q >"$T/o.jsonl"
check "$T/o.jsonl" 'assert [r["video_frame_index"] for r in rows] == list(range(0, 240, 20)), rows'

# 2. Live policy: the file played as a camera at 1000 fps, faster than the matcher. Every frame
# is either processed or dropped (counted); nothing queues.
"$MAKE_VIDEO" --list "$EX/summer.txt" -o "$T/fast.avi" --fps 1000 --size 640x480 --fourcc MJPG >/dev/null
"$M" --map "$T/m.h5" --video "$T/fast.avi" --realtime >"$T/o.jsonl" 2>"$T/err"
check "$T/o.jsonl" '
d = rows[-1]["dropped_frames"]
assert d > 0 and len(rows) + d == 240, (len(rows), d)
idx = [r["video_frame_index"] for r in rows]
assert idx == sorted(idx) and len(set(idx)) == len(idx)
assert all(a["dropped_frames"] <= b["dropped_frames"] for a, b in zip(rows, rows[1:]))'
grep -q "dropped (newest-frame policy)" "$T/err" || fail "drop summary"

# A stream is stopped by a signal (Ctrl-C, systemd's SIGTERM) between two frames: exit 0, the
# summary printed, every line of stdout and --output whole. The 24 s video at 10 fps in real
# time is stopped once 5 lines are out.
# wait_lines FILE N: until FILE holds N lines (30 s at most).
wait_lines() {
  for _ in $(seq 300); do
    [ -f "$1" ] && [ "$(wc -l <"$1")" -ge "$2" ] && return 0
    sleep 0.1
  done
}
for sig in INT TERM; do
  rm -f "$T/stop.jsonl"
  # Job control on while it starts: a script's background job would start with SIGINT ignored,
  # which mapmatch respects (as nohup's SIGHUP below).
  set -m
  "$M" --map "$T/m.h5" --video "$T/v.avi" --realtime --output "$T/stop.jsonl" \
    >"$T/stop_stdout.jsonl" 2>"$T/err" &
  PID=$!
  set +m
  wait_lines "$T/stop.jsonl" 5
  kill -s "$sig" "$PID"
  rc=0; wait "$PID" || rc=$?
  [ "$rc" = 0 ] || { cat "$T/err"; fail "SIG$sig: exit $rc"; }
  grep -q "frames processed, .*; stopped by SIG$sig" "$T/err" || { cat "$T/err"; fail "SIG$sig summary"; }
  cmp -s "$T/stop.jsonl" "$T/stop_stdout.jsonl" || fail "SIG$sig: --output differs from stdout"
  check "$T/stop.jsonl" 'assert 5 <= len(rows) < 240, len(rows)'
done
# A signal the run was started ignoring (nohup's SIGHUP) stays ignored: the run goes on until
# SIGINT stops it.
rm -f "$T/hup.jsonl"
set -m
(trap '' HUP; exec "$M" --map "$T/m.h5" --video "$T/v.avi" --realtime >"$T/hup.jsonl" 2>"$T/err") &
PID=$!
set +m
wait_lines "$T/hup.jsonl" 3
kill -s HUP "$PID"
sleep 1
kill -0 "$PID" 2>/dev/null || { cat "$T/err"; fail "SIGHUP ended a run started with SIGHUP ignored"; }
kill -s INT "$PID"
rc=0; wait "$PID" || rc=$?
[ "$rc" = 0 ] && grep -q "; stopped by SIGINT" "$T/err" || { cat "$T/err"; fail "nohup run: exit $rc"; }

# 3. NMEA along the route (derived from the map's real GPS, one epoch per frame at 10 Hz), played
# in real time with the video: frames are gated by fresh fixes and matched within the gate.
"$PY" - "$EX/gps_summer.csv" "$EX/summer.txt" "$T/route.nmea" <<'PYEOF'
import sys, datetime
gps = {}
for line in open(sys.argv[1]).read().splitlines()[1:]:
    f, lat, lon = line.split(","); gps[f] = (float(lat), float(lon))
frames = [l.strip() for l in open(sys.argv[2]) if l.strip()]
def ck(b):
    s = 0
    for c in b: s ^= ord(c)
    return "$%s*%02X" % (b, s)
def dm(v, lat):
    h = ("N" if v >= 0 else "S") if lat else ("E" if v >= 0 else "W"); v = abs(v); d = int(v)
    return ("%02d%07.4f" if lat else "%03d%07.4f") % (d, (v - d) * 60), h
t0 = datetime.datetime(2024, 6, 1, 12, 0, 0)
with open(sys.argv[3], "w") as out:
    out.write("this is not NMEA\n$GPGGA,garbage*00\n")  # garbage: reported, skipped
    for i, f in enumerate(frames):
        if f not in gps: continue
        t = t0 + datetime.timedelta(seconds=i / 10)
        hms = t.strftime("%H%M%S") + ".%02d" % (t.microsecond // 10000)
        (la, lh), (lo, loh) = dm(gps[f][0], True), dm(gps[f][1], False)
        out.write(ck("GPRMC,%s,A,%s,%s,%s,%s,0.0,0.0,%s,,," % (hms, la, lh, lo, loh, t.strftime("%d%m%y"))) + "\r\n")
        out.write(ck("GPGGA,%s,%s,%s,%s,%s,1,08,0.9,10.0,M,0.0,M,," % (hms, la, lh, lo, loh)) + "\r\n")
PYEOF
"$M" --map "$T/m.h5" --video "$T/v.avi" --realtime --gnss-nmea "$T/route.nmea" >"$T/o.jsonl" 2>"$T/err"
grep -q "route.nmea: line 1" "$T/err" || { cat "$T/err"; fail "garbage line not reported"; }
check "$T/o.jsonl" '
fresh = [r for r in rows if r["fix"] == "fresh"]
assert len(fresh) > 0.8 * len(rows), (len(fresh), len(rows))
assert all(r["gated"] and r["num_candidates"] < 240 and r["fix_age_s"] <= 2 for r in fresh)
good = sum(r["status"] == "matched" and abs(r["video_frame_index"] - r["best_frame"]) <= 5 for r in fresh)
assert good > 0.8 * len(fresh), good'
# A GGA-only receiver (no RMC: no date in the stream) on a pipe: dated by this machine's
# clock, its fixes gate the frames too.
grep -v GPRMC "$T/route.nmea" >"$T/gga.nmea"
cat "$T/gga.nmea" | "$M" --map "$T/m.h5" --video "$T/short.avi" --realtime --every-s 1 \
  --gnss-nmea - >"$T/o.jsonl" 2>"$T/err"
check "$T/o.jsonl" 'assert sum(r["fix"] != "none" for r in rows) >= 1, [r["fix"] for r in rows]'
! grep -q "before any date" "$T/err" || { cat "$T/err"; fail "GGA-only stream: epochs without a date"; }
# The same stream on stdin through a pipe is read as it comes.
cat "$T/route.nmea" | "$M" --map "$T/m.h5" --video "$T/short.avi" --realtime --every-s 1 \
  --gnss-nmea - >"$T/o.jsonl" 2>"$T/err"
grep -q "NMEA stdin: end of the NMEA stream" "$T/err" || { cat "$T/err"; fail "stdin end"; }
check "$T/o.jsonl" 'assert len(rows) == 4 and all(r["fix"] in ("fresh", "stale", "none") for r in rows)'
# Standard input redirected from the log file is that log, replayed in real time: the first
# frames are gated near the route's start (read as a stream, every fix came at once and the
# route's last fix, 24 s ahead, gated them).
"$M" --map "$T/m.h5" --video "$T/short.avi" --realtime --every-s 1 --gnss-nmea - <"$T/route.nmea" \
  >"$T/o.jsonl" 2>"$T/err"
check "$T/o.jsonl" '
assert len(rows) == 4, len(rows)
fresh = [r for r in rows if r["fix"] == "fresh"]
assert len(fresh) >= 3, rows
assert all(r["gated"] and r["best_frame"] <= r["video_frame_index"] + 10 for r in fresh), fresh'

# 4. gpsd absent: said once, every frame ungated, exit 0, no hang.
timeout 120 "$M" --map "$T/m.h5" --video "$T/short.avi" --realtime --every-s 1 --gpsd 127.0.0.1:1 \
  >"$T/o.jsonl" 2>"$T/err" || { cat "$T/err"; fail "gpsd absent: exit"; }
grep -q "gpsd 127.0.0.1:1: not reachable" "$T/err" || { cat "$T/err"; fail "gpsd absent message"; }
[ "$(grep -c "not reachable" "$T/err")" -eq 1 ] || { cat "$T/err"; fail "gpsd absent said more than once"; }
check "$T/o.jsonl" 'assert len(rows) == 4 and all(r["fix"] == "none" and not r["gated"] for r in rows)'
expect_fail 1 "not HOST:PORT" "$M" --map "$T/m.h5" --video "$T/v.avi" --realtime --gpsd nohost

# 5. A real gpsd (gpsfake on 127.0.0.1) replaying the real 4Seasons NMEA log (Munich, far from
# this map: gated frames have an empty gate), then gone mid-run.
need_dataset "$NMEA_REAL"
command -v gpsfake >/dev/null || fail "gpsfake missing (apt-get install gpsd gpsd-clients)"
head -3000 "$NMEA_REAL" | tail -n +2 >"$T/real.nmea"  # whole lines only
PORT=$((20000 + RANDOM % 20000))
# gpsfake leaves its control socket (gpsfake-PID.sock in $TMPDIR) behind when it is killed:
# inside this test's directory it goes with it.
TMPDIR="$T" gpsfake -q -n -c 0.01 -P "$PORT" "$T/real.nmea" >"$T/gpsfake.log" 2>&1 &
GPSFAKE=$!
FEEDER= SILENT=
trap 'kill $GPSFAKE $FEEDER $SILENT 2>/dev/null || true; rm -rf "$TMP"' EXIT
for _ in $(seq 50); do gpspipe -w -n 3 "127.0.0.1:$PORT" >/dev/null 2>&1 && break; sleep 0.2; done
"$M" --map "$T/m.h5" --video "$T/v.avi" --realtime --gpsd "127.0.0.1:$PORT" >"$T/o.jsonl" 2>"$T/err" &
MM=$!
sleep 12
kill "$GPSFAKE"; wait "$GPSFAKE" 2>/dev/null || true
timeout 60 tail --pid="$MM" -f /dev/null || fail "mapmatch hung after gpsd went away"
wait "$MM" || { cat "$T/err"; fail "mapmatch exit after gpsd went away"; }
grep -q "gpsd 127.0.0.1:$PORT: connection lost" "$T/err" || { cat "$T/err"; fail "lost message"; }
check "$T/o.jsonl" '
assert len(rows) == 240
fresh = [r for r in rows if r["fix"] == "fresh"]
assert len(fresh) > 30, len(fresh)
assert all(r["gated"] and r["status"] == "no_candidates" for r in fresh)  # Munich vs Norway
tail = rows[-30:]  # the last 3 s, over 8 s after gpsd went away
assert all(r["fix"] == "stale" and not r["gated"] and r["status"] != "no_candidates" for r in tail)'

# 6. Bad sources: an absent camera, a missing video, a truncated video.
# OpenCV's camera backend leaks a few bytes when a device cannot be opened (inside a
# plugin it loads; not memory of ours): leak checking is off for this one command only.
expect_fail 1 "camera 97 cannot be opened" \
  env ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0" "$M" --map "$T/m.h5" --camera 97
# OpenCV's video backends leak a few bytes probing a file that does not exist.
expect_fail 1 "nope.avi: cannot be opened as a video" \
  env ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0" "$M" --map "$T/m.h5" --video "$T/nope.avi"
head -c $(($(stat -c %s "$T/v.avi") / 2)) "$T/v.avi" >"$T/half.avi"
expect_fail 1 "half.avi: video ended after [0-9]+ of 240 frames" \
  "$M" --map "$T/m.h5" --video "$T/half.avi" --output "$T/half.jsonl"
[ "$(wc -l <"$T/half.jsonl")" -gt 50 ] || fail "the frames before the cut were not written"
# ... played as a camera too (--realtime): the early end is an error, not the end of the file.
expect_fail 1 "half.avi: video ended after [0-9]+ of 240 frames" \
  "$M" --map "$T/m.h5" --video "$T/half.avi" --realtime -q
# A source that stalls (a camera unplugged mid-walk: here a pipe whose writer stops sending and
# stays open, so the reader blocks inside FFmpeg for good) ends the run with an error after
# --stall-timeout-s, and the tool exits: it does not wait for the blocked reader.
mkfifo "$T/stall.avi"
# Without --realtime a pipe would be read in order on the matching thread, where a stalled
# writer blocks it for good: refused up front (before anything opens the pipe).
expect_fail 1 "stall.avi: not a regular file \\(a pipe, device or network stream\\): it is live input" \
  timeout 30 "$M" --map "$T/m.h5" --video "$T/stall.avi"
(head -c 300000 "$T/v.avi"; exec sleep 60) >"$T/stall.avi" 2>/dev/null &
WRITER=$!
expect_fail 1 "stall.avi: no frame for 1 s \\(camera stalled or unplugged\\)" \
  timeout 30 "$M" --map "$T/m.h5" --video "$T/stall.avi" --realtime --stall-timeout-s 1 \
  --output "$T/stall.jsonl"
kill "$WRITER" 2>/dev/null || true; wait "$WRITER" 2>/dev/null || true
[ "$(wc -l <"$T/stall.jsonl")" -gt 5 ] || fail "the frames before the stall were not written"
expect_fail 105 "^--stall-timeout-s: .0. must be a finite number > 0" "$M" --map "$T/m.h5" --video "$T/v.avi" --stall-timeout-s 0
expect_fail 105 "^--stall-timeout-s: Value 1e10 not in range" "$M" --map "$T/m.h5" --video "$T/v.avi" --stall-timeout-s 1e10
# A map channel on depth or infrared cannot be matched from color frames: refused up front.
"$MAKE_MAP" "$T/mixed.h5" "$EX/summer.txt" - 64 32 500 gist/color gist/infrared
echo '{"earlier": "results"}' >"$T/prev.jsonl"
expect_fail 1 "live input gives color frames only, but the matcher also uses gist/infrared" \
  "$M" --map "$T/mixed.h5" --video "$T/v.avi" -q --output "$T/prev.jsonl"
grep -q earlier "$T/prev.jsonl" || fail "a refused live run emptied its --output"
"$M" --map "$T/mixed.h5" --video "$T/v.avi" --every-s 8 --channels gist/color -q >"$T/o.jsonl" ||
  fail "live matching with the color channel alone"
expect_fail 1 "no such file or device" "$M" --map "$T/m.h5" --video "$T/v.avi" --realtime \
  --gnss-nmea "$T/nope.nmea"
# 7. Fix sources that misbehave.
# A recorded video read as fast as it decodes cannot meet fixes that arrive in real time.
expect_fail 1 "--gnss-nmea with --video needs --realtime" \
  "$M" --map "$T/m.h5" --video "$T/v.avi" --gnss-nmea "$T/route.nmea"
expect_fail 1 "--gpsd with --video needs --realtime" \
  "$M" --map "$T/m.h5" --video "$T/v.avi" --gpsd 127.0.0.1:2947
# A folder is no NMEA source.
expect_fail 1 "$T: a directory, not an NMEA log" \
  "$M" --map "$T/m.h5" --video "$T/short.avi" --realtime --gnss-nmea "$T"
# A full disk under --output (and a reader gone from standard output) stops the stream with an
# error naming it, at once.
expect_fail 1 "/dev/full: write failed: No space left on device after 0 complete lines" \
  "$M" --map "$T/m.h5" --video "$T/short.avi" --output /dev/full
expect_fail 1 "standard output: write failed: No space left on device after 0 complete lines" \
  sh -c "exec '$M' --map '$T/m.h5' --video '$T/short.avi' >/dev/full"
# A recorded log whose receiver took 3 s to lock (void RMC epochs first) plays from its first
# epoch: no fix for the first 3 s of the walk, then fresh ones (it played from its first fix,
# 3 s early, before).
"$PY" - "$T/route.nmea" "$T/late_lock.nmea" <<'PYEOF'
import sys
lines = [l for l in open(sys.argv[1]) if l.startswith("$GPRMC")]
def ck(b):
    s = 0
    for c in b: s ^= ord(c)
    return "$%s*%02X" % (b, s)
with open(sys.argv[2], "w") as out:
    for i, l in enumerate(lines[:80]):
        f = l.split("*")[0][1:].split(",")
        if i < 30:  # 3 s at 10 Hz before the first lock: status V, no position
            f = f[:2] + ["V", "", "", "", ""] + f[7:]
        out.write(ck(",".join(f)) + "\r\n")
PYEOF
"$M" --map "$T/m.h5" --video "$T/mid.avi" --realtime --gnss-nmea "$T/late_lock.nmea" \
  >"$T/o.jsonl" 2>"$T/err" || { cat "$T/err"; fail "late-lock log"; }
check "$T/o.jsonl" '
early = [r["fix"] for r in rows if r["frame_time_s"] < 2.5]
late = [r["fix"] for r in rows if 4.0 < r["frame_time_s"] < 7.0]
assert early and all(f == "none" for f in early), early
assert late and sum(f == "fresh" for f in late) > 0.8 * len(late), late'
# ... but void epochs dated far earlier (many receivers date them 1980-01-06 before lock) are a
# placeholder, not the start of the recording: replayed from the first correctly dated epoch.
sed -E '/^\$GPRMC,[0-9.]+,V/s/,[0-9]{6},,,/,060180,,,/' "$T/late_lock.nmea" | "$PY" -c '
import sys
for l in sys.stdin:
    b = l.strip()[1:].split("*")[0]
    s = 0
    for c in b: s ^= ord(c)
    print("$%s*%02X" % (b, s), end="\r\n")' >"$T/late_1980.nmea"
grep -q ",060180," "$T/late_1980.nmea" || fail "no 1980 void epoch in the derived log"
"$M" --map "$T/m.h5" --video "$T/short.avi" --realtime --gnss-nmea "$T/late_1980.nmea" \
  >"$T/o.jsonl" 2>"$T/err" || { cat "$T/err"; fail "1980-dated void epochs"; }
check "$T/o.jsonl" 'assert sum(r["fix"] == "fresh" for r in rows) > 0.5 * len(rows), [r["fix"] for r in rows]'
# A FIFO with no writer yet does not hang the tool; a writer that comes, goes and comes back is
# said to end and be back, and its fixes gate again.
# The writer's clock starts once mapmatch holds the FIFO open (the walk starts then, within
# milliseconds), not when the test spawns it: a slow start-up cannot shift it.
mkfifo "$T/gps.fifo"
"$M" --map "$T/m.h5" --video "$T/mid.avi" --realtime --gnss-nmea "$T/gps.fifo" \
  >"$T/o.jsonl" 2>"$T/err" &
MMF=$!
for _ in $(seq 300); do
  ls -l "/proc/$MMF/fd" 2>/dev/null | grep -q "gps.fifo" && break
  sleep 0.1
done
# (The feeder is a subshell: without its own EXIT trap, killing it would run this script's.)
(trap - EXIT; sleep 1; head -40 "$T/route.nmea" >"$T/gps.fifo"; sleep 2
 head -40 "$T/route.nmea" >"$T/gps.fifo") &
FEEDER=$!
timeout 60 tail --pid="$MMF" -f /dev/null || fail "mapmatch hung on an NMEA FIFO"
wait "$MMF" || { cat "$T/err"; fail "NMEA FIFO"; }
kill "$FEEDER" 2>/dev/null || true; wait "$FEEDER" 2>/dev/null || true; FEEDER=
grep -q "gps.fifo: end of the NMEA stream.*reopening it every 1 s" "$T/err" ||
  { cat "$T/err"; fail "FIFO end not said"; }
grep -q "gps.fifo: NMEA stream back" "$T/err" || { cat "$T/err"; fail "FIFO return not said"; }
check "$T/o.jsonl" '
assert all(r["fix"] == "none" for r in rows if r["frame_time_s"] < 0.5), "a fix before the writer"
# The first writer fixes (at about 1 s) are 2 s old by 3 s: a fresh fix after 4.2 s comes
# from the second writer, read after the reopen.
assert any(r["fix"] == "fresh" for r in rows if r["frame_time_s"] > 4.2), "no fix after the return"'
# A gpsd whose connection is reset (gpsd killed with unread data, a tunnel dropped): libgps's
# last write to it raised SIGPIPE, which ended the whole run. Now: "connection lost", matching
# goes on ungated, exit 0.
"$PY" - "$T/rst.port" <<'PYEOF' &
import socket, struct, sys, time
s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(("127.0.0.1", 0)); s.listen(8)
open(sys.argv[1], "w").write(str(s.getsockname()[1]))
c, _ = s.accept()
c.sendall(b'{"class":"VERSION","release":"3.22","rev":"3.22","proto_major":3,"proto_minor":14}\n')
for i in range(10):
    c.sendall(b'{"class":"TPV","device":"/dev/x","mode":3,"time":"2024-06-01T12:00:%02d.000Z",'
              b'"lat":64.88452,"lon":13.06927,"altHAE":10.0}\n' % i)
    time.sleep(0.1)
c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
c.close()  # a reset, not a close
s.settimeout(10)
try:
    s.accept()[0].close()  # the retry
except socket.timeout:
    pass
PYEOF
RST=$!
for _ in $(seq 50); do [ -s "$T/rst.port" ] && break; sleep 0.1; done
rc=0
"$M" --map "$T/m.h5" --video "$T/mid.avi" --realtime --every-s 1 \
  --gpsd "127.0.0.1:$(cat "$T/rst.port")" >"$T/o.jsonl" 2>"$T/err" || rc=$?
kill "$RST" 2>/dev/null || true; wait "$RST" 2>/dev/null || true
[ "$rc" = 0 ] || { cat "$T/err"; fail "a reset gpsd connection ended the run (exit $rc)"; }
grep -q "connection lost" "$T/err" || { cat "$T/err"; fail "reset gpsd: no 'connection lost'"; }
check "$T/o.jsonl" 'assert len(rows) >= 6 and rows[-1]["fix"] != "fresh", rows[-1]'
# A port that accepts connections but is not gpsd (another service): said once, no fix, no
# "connected".
"$PY" - "$T/silent.port" <<'PYEOF' &
import socket, sys, time
s = socket.socket(); s.bind(("127.0.0.1", 0)); s.listen(8)
open(sys.argv[1], "w").write(str(s.getsockname()[1]))
s.settimeout(30)
conns = []
end = time.time() + 30
while time.time() < end:
    try:
        c, _ = s.accept(); conns.append(c)  # accepted, never answered
    except socket.timeout:
        break
PYEOF
SILENT=$!
for _ in $(seq 50); do [ -s "$T/silent.port" ] && break; sleep 0.1; done
"$M" --map "$T/m.h5" --video "$T/mid.avi" --realtime --every-s 1 \
  --gpsd "127.0.0.1:$(cat "$T/silent.port")" >"$T/o.jsonl" 2>"$T/err" || { cat "$T/err"; fail "silent port"; }
kill "$SILENT" 2>/dev/null || true; SILENT=
grep -q "connected, but it does not answer as gpsd" "$T/err" || { cat "$T/err"; fail "not-gpsd notice"; }
! grep -q ": connected$" "$T/err" || { cat "$T/err"; fail "a silent port was called connected"; }
check "$T/o.jsonl" 'assert all(r["fix"] == "none" for r in rows)'
# A real gpsd whose receiver loses its position but still sees satellites: gpsd goes on sending
# SKY reports without a position. The last fix must age out (it stayed "fresh" for as long as
# the SKY reports came, before).
"$PY" - "$T/route.nmea" "$T/sky_only.nmea" <<'PYEOF'
import sys
src = open(sys.argv[1]).read().splitlines()
def ck(b):
    s = 0
    for c in b: s ^= ord(c)
    return "$%s*%02X" % (b, s)
gsv = ck("GPGSV,1,1,04,03,45,111,40,04,30,270,38,06,60,010,42,13,20,292,35")
rmc = [l for l in src if l.startswith("$GPRMC,")]
gga = [l for l in src if l.startswith("$GPGGA,") and len(l) > 30]  # not the garbage line
with open(sys.argv[2], "w") as out:
    for r, g in list(zip(rmc, gga))[:150]:  # 450 sentences with positions: 9 s at 0.02 s each
        out.write(r + "\r\n" + g + "\r\n" + gsv + "\r\n")
    for _ in range(1200):
        out.write(gsv + "\r\n")
PYEOF
PORT=$((20000 + RANDOM % 20000))
TMPDIR="$T" gpsfake -q -n -c 0.02 -P "$PORT" "$T/sky_only.nmea" >"$T/gpsfake2.log" 2>&1 &
GPSFAKE=$!
for _ in $(seq 50); do gpspipe -w -n 3 "127.0.0.1:$PORT" >/dev/null 2>&1 && break; sleep 0.2; done
"$M" --map "$T/m.h5" --video "$T/v.avi" --realtime --gpsd "127.0.0.1:$PORT" >"$T/o.jsonl" 2>"$T/err" ||
  { cat "$T/err"; fail "gpsd with SKY reports only"; }
kill "$GPSFAKE" 2>/dev/null || true; wait "$GPSFAKE" 2>/dev/null || true
check "$T/o.jsonl" '
fresh = [r["frame_time_s"] for r in rows if r["fix"] == "fresh"]
assert fresh, "no fix from gpsd at all"
# Positions stop 9 s into the log (later if gpsfake runs slow), SKY reports go on for 24 s more:
# the frames after the last fresh one must all be stale, and for a long stretch of the walk
# (the old source kept the fix fresh until the SKY reports stopped, past the end of the walk).
last = max(fresh)
after = [r["fix"] for r in rows if r["frame_time_s"] > last]
assert last < 19, last
assert after and all(f == "stale" for f in after), after'
echo "mapmatch live test passed"
