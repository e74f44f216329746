#!/usr/bin/env bash
# ctest cases for mapimport: help, end-to-end imports of real datasets, derived GNSS, failures.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
MAPIMPORT="$TOOLS/mapimport"


# --help
help_lists "$MAPIMPORT" -- --openmpr --images --gnss --depth --infrared --output \
  --derive-gnss-track --derive-seed --derive-speed-mps --gnss-noise-m --noise-seed \
  --gnss-from-exif --gnss-log --video

# Usage errors: CLI11 exit codes (>= 100), and no input.
expect_fail 106 "required" "$MAPIMPORT" --images x
expect_fail 1 "give an input" "$MAPIMPORT" -o "$TMP/x.csv"
expect_fail 108 "excludes" "$MAPIMPORT" --openmpr a --images b -o "$TMP/x.csv"
expect_fail 107 "requires" "$MAPIMPORT" --gnss g.csv --openmpr a -o "$TMP/x.csv"
expect_fail 1 "--gnss-from-exif and --gnss are alternatives" "$MAPIMPORT" --images a \
  --gnss-from-exif --gnss g.csv -o "$TMP/x.csv"
expect_fail 1 "--gnss-log and --gnss are alternatives" "$MAPIMPORT" --images a \
  --gnss-log g.gpx --gnss g.csv -o "$TMP/x.csv"
expect_fail 1 "--time-offset-s goes with" "$MAPIMPORT" --images a --time-offset-s 2 -o "$TMP/x.csv"

# Data errors name the file and line; nothing is written.
printf 'a.png\nmissing.png\n' >"$TMP/list.txt"
printf 'not an image' >"$TMP/a.png"
expect_fail 1 "list.txt:1: color image .* cannot be read" "$MAPIMPORT" --images "$TMP/list.txt" \
  -o "$TMP/bad.csv"
[[ ! -e "$TMP/bad.csv" ]] || fail "output written on error"
expect_fail 1 "no such file" "$MAPIMPORT" --images "$TMP/nothing.txt" -o "$TMP/bad.csv"

need_dataset "$DATA/nordland_64x32"

# Gardens Point list.
"$MAPIMPORT" --images "$DATA/gardens_point/day_left.txt" -o "$TMP/left.csv" >"$TMP/out"
grep -q "200 frames, 0 GNSS fixes, modalities color" "$TMP/out" || fail "summary: $(cat "$TMP/out")"
[[ $(grep -vc '^#' "$TMP/left.csv") -eq 201 ]] || fail "left.csv row count"
head -3 "$TMP/left.csv" | grep -q '^frame_id,timestamp_s,color$' || fail "left.csv header"

# --json summary, parsed back.
"$MAPIMPORT" --images "$DATA/gardens_point/day_left.txt" -o "$TMP/left.csv" --json >"$TMP/out.json"
/usr/bin/python3 - "$TMP/out.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert j["frames"] == 200 and j["fixes"] == 0 and j["depth"] is False, j
assert j["derived"] == [] and j["warnings"] == [], j
PY

# Corridor folder.
"$MAPIMPORT" --images "$DATA/corridor/ref" -o "$TMP/ref.csv" | grep -q "111 frames"

# Nordland summer with GPS; a GNSS row naming an unknown image is an error with its line.
"$MAPIMPORT" --images "$DATA/nordland_64x32/summer.txt" --gnss "$DATA/nordland_64x32/gps_summer.csv" \
  -o "$TMP/summer.csv" | grep -q "1788 frames, 1417 GNSS fixes"
grep -q '^summer/images-00210.png,20,.*,63.43698,10.40567$' "$TMP/summer.csv" || fail "summer fix"
expect_fail 1 "gps_winter.csv:2: frame_file 'winter/images-00210.png' names no image" \
  "$MAPIMPORT" --images "$DATA/nordland_64x32/summer.txt" \
  --gnss "$DATA/nordland_64x32/gps_winter.csv" -o "$TMP/x.csv"

# Derived GNSS: day_left and day_right laid on the same real track coincide frame by frame.
TRACK="$DATA/gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv"
"$MAPIMPORT" --images "$DATA/gardens_point/day_left.txt" --derive-gnss-track "$TRACK" \
  --derive-seed 7 -o "$TMP/left_gnss.csv" >"$TMP/out" 2>"$TMP/err"
grep -q "200 frames, 200 GNSS fixes" "$TMP/out" || fail "derived summary"
grep -q "note: derived: gnss laid along track" "$TMP/err" || fail "derived note on stderr"
grep -q "^# derived: gnss laid along track .*seed 7" "$TMP/left_gnss.csv" || fail "manifest label"
"$MAPIMPORT" --images "$DATA/gardens_point/day_right.txt" --derive-gnss-track "$TRACK" \
  --derive-seed 7 -o "$TMP/right_gnss.csv" >/dev/null 2>&1
diff <(grep -v '^#' "$TMP/left_gnss.csv" | cut -d, -f4-) \
     <(grep -v '^#' "$TMP/right_gnss.csv" | cut -d, -f4-) >/dev/null || fail "left/right differ"
# Noise on top, deterministic for a seed; re-importing the manifest keeps the labels.
for run in 1 2; do
  "$MAPIMPORT" --traversal "$TMP/right_gnss.csv" --gnss-noise-m 3 --noise-seed 11 \
    -o "$TMP/noisy$run.csv" >/dev/null 2>&1
done
cmp -s "$TMP/noisy1.csv" "$TMP/noisy2.csv" || fail "noise not deterministic"
grep -q "^# derived: gnss noise" "$TMP/noisy1.csv" || fail "noise label"
grep -q "^# derived: gnss laid along track" "$TMP/noisy1.csv" || fail "track label kept"
"$MAPIMPORT" --traversal "$TMP/right_gnss.csv" --gnss-noise-m 3 --noise-seed 12 \
  -o "$TMP/noisy3.csv" >/dev/null 2>&1
! cmp -s "$TMP/noisy1.csv" "$TMP/noisy3.csv" || fail "different seeds gave the same noise"
expect_fail 1 "longer than track" "$MAPIMPORT" --images "$DATA/gardens_point/day_left.txt" \
  --derive-gnss-track "$TRACK" --derive-speed-mps 200 -o "$TMP/x.csv"
expect_fail 1 "no GNSS fix" "$MAPIMPORT" --images "$DATA/gardens_point/day_left.txt" \
  --gnss-noise-m 3 -o "$TMP/x.csv"

# Photos whose EXIF times are the camera's clock on UTC+2 without a time zone tag, matched to a
# real GNSS log (fenix 2 run, UTC): --time-offset-s -7200 puts them on the log. A fourth photo
# carries a GPS time stamp (satellite time), which the offset must not shift. DERIVED tags on
# real Gardens Point frames (tag_test_photo).
TAG="$2"
mkdir -p "$TMP/exif"
for k in 0 1 2 3; do
  src="$DATA/gardens_point/day_left/Image00$k.jpg"
  case $k in
    0) "$TAG" "$src" "$TMP/exif/p0.jpg" --original "2015:08:15 16:46:49" ;;
    1) "$TAG" "$src" "$TMP/exif/p1.jpg" --original "2015:08:15 16:46:51" ;;
    2) "$TAG" "$src" "$TMP/exif/p2.jpg" --original "2015:08:15 16:46:52" ;;
    3) "$TAG" "$src" "$TMP/exif/p3.jpg" --original "2015:08:15 16:46:50" \
         --gps-utc "2015:08:15 14:46:50" ;;
  esac
done
"$MAPIMPORT" --images "$TMP/exif" --gnss-log "$TRACK" --time-offset-s -7200 \
  -o "$TMP/exif.csv" >"$TMP/exif_out" 2>&1 || { cat "$TMP/exif_out" >&2; fail "exif import"; }
grep -q "3 photo(s) timed by the camera clock without a time zone.*time offset (-7200 s)" \
  "$TMP/exif_out" || { cat "$TMP/exif_out" >&2; fail "no warning about the camera clock"; }
grep -q "mixed capture times: 1 photo(s) by their GPS time stamp" "$TMP/exif_out" ||
  { cat "$TMP/exif_out" >&2; fail "no warning about mixed time sources"; }
"$PY" - "$TMP/exif.csv" "$TRACK" <<'PY'
import csv, sys
rows = list(csv.DictReader(l for l in open(sys.argv[1]) if not l.startswith("#")))
track = {float(r["utc_unix_s"]): r for r in csv.DictReader(open(sys.argv[2]))}
ids = [r["frame_id"].split("/")[-1] for r in rows]
assert ids == ["p0.jpg", "p3.jpg", "p1.jpg", "p2.jpg"], ids
for r, t in zip(rows, [1439650009, 1439650010, 1439650011, 1439650012]):
    assert abs(float(r["timestamp_s"]) - t) < 1e-6, (r["frame_id"], r["timestamp_s"], t)
    assert r["lat_deg"] not in ("", "nan"), r
    if float(t) in track:  # on a log sample: the fix is that sample's
        assert abs(float(r["lat_deg"]) - float(track[float(t)]["lat"])) < 1e-7, r
PY
# Without the offset the camera-clock photos lie two hours after the log: only the GPS-stamped
# one gets a fix.
"$MAPIMPORT" --images "$TMP/exif" --gnss-log "$TRACK" -o "$TMP/exif0.csv" >"$TMP/exif_out" 2>&1
grep -q "set a time offset if the camera was not on UTC" "$TMP/exif_out" ||
  { cat "$TMP/exif_out" >&2; fail "no hint about the time offset"; }
[[ $(grep -v '^#' "$TMP/exif0.csv" | awk -F, 'NR > 1 && $4 != "" && $4 != "nan"' | wc -l) -eq 1 ]] ||
  { cat "$TMP/exif0.csv" >&2; fail "without the offset, only the GPS-stamped photo has a fix"; }

# OpenMPR layout built from the real 7-Scenes RGB-D files (the JPEG color is copied under a .png
# name, which OpenCV reads by content; infrared is a copy of the color image, since the fixture
# has none: this checks the layout, not the modality).
S="$DATA/sevenscenes_stairs_mini/seq-01"
# The RGB-D folder itself given as photos: its 16-bit depth PNGs are refused as color images,
# named (they used to be imported as color frames, and only mapbuild failed on them).
expect_fail 1 "frame-000000.depth.png' is a 16-bit PNG \\(a depth image\\?\\); color images must be 8-bit" \
  "$MAPIMPORT" --images "$S" -o "$TMP/x.csv"
[[ ! -e "$TMP/x.csv" ]] || fail "output written on a refused import"
mkdir -p "$TMP/omp"
for k in 0 1 2; do
  p=$((k * 5 + 1))  # prefixes 1, 6, 11: numeric order differs from lexicographic
  cp "$S/frame-00000$k.color.jpg" "$TMP/omp/${p}color.png"
  cp "$S/frame-00000$k.depth.png" "$TMP/omp/${p}depth.png"
  cp "$S/frame-00000$k.color.jpg" "$TMP/omp/${p}rightIR.png"
done
printf '1\t3016.1234\t12009.8765\t0\t0\t1\n2\t3016.1240\t12009.8770\t0\t0\t0\n3\t3016.1250\t12009.8780\t0\t0\t0\n' \
  >"$TMP/omp/of.txt"
"$MAPIMPORT" --openmpr "$TMP/omp" -o "$TMP/omp.csv" | grep -q "3 frames, 3 GNSS fixes, modalities color+depth+infrared"
grep -v '^#' "$TMP/omp.csv" | sed -n 2p | grep -q '^1color.png,0,.*,30.26872333' || fail "omp row 1"
grep -v '^#' "$TMP/omp.csv" | sed -n 4p | grep -q '^11color.png,2,' || fail "omp numeric order"
printf '1\t3016.1234\t12009.8765\n2\t3061.0\t12009.8770\n3\t3016.1250\t12009.8780\n' >"$TMP/omp/of.txt"
expect_fail 1 "of.txt:2: latitude: NMEA value 3061 has minutes" "$MAPIMPORT" --openmpr "$TMP/omp" \
  -o "$TMP/x.csv"
rm "$TMP/omp/6depth.png"
expect_fail 1 "6color.png has no matching 6depth.png" "$MAPIMPORT" --openmpr "$TMP/omp" -o "$TMP/x.csv"
echo "mapimport: all cases passed"
