#!/usr/bin/env bash
# The main job on the bundled example route (examples/nordland): build the tools, import the
# summer (database) and winter (query) traversals with their real GPS, add seeded GNSS noise to
# the query side (labelled as derived: both seasons carry the same recorded track), build the
# route map, inspect and validate it, run the online matcher with ground truth, and print the
# evaluation and where the pictures are.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD=${BUILD_DIR:-$ROOT/build}
OUT=${OUT_DIR:-$ROOT/out/demo}
EX=$ROOT/examples/nordland
mkdir -p "$OUT"

cmake -S "$ROOT" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j"$(nproc)" --target mapimport mapbuild mapinfo mapmatch
BIN=$BUILD/tools

echo "== import traversals"
"$BIN/mapimport" --images "$EX/summer.txt" --gnss "$EX/gps_summer.csv" --name summer \
  -o "$OUT/summer.csv"
# The winter GPS is the same recorded track as summer's: add 1-sigma 10 m, 60 s-correlated noise
# (seeded) so the query side behaves like an independent receiver pass.
"$BIN/mapimport" --images "$EX/winter.txt" --gnss "$EX/gps_winter.csv" --name winter \
  --gnss-noise-m 10 --noise-seed 7 --noise-correlation-s 60 --frame-interval-s 10 \
  -o "$OUT/winter.csv"

echo "== build the route map"
# 64x32 grey frames: whole-image GIST at the native size (ORB needs larger images; LDB's
# illumination-invariant color transform is constant on grey images). Frames are ~250 m apart,
# so the GNSS gate suits a train: 500 m.
"$BIN/mapbuild" --traversal "$OUT/summer.csv" -o "$OUT/nordland.h5" --channels gist/color \
  --image-size 64x32 --gist-internal-width 64 --gist-internal-height 32 \
  --gnss-radius-m 500 --n-q 10 --threshold 0.16

echo "== map summary"
"$BIN/mapinfo" "$OUT/nordland.h5" --validate --geojson "$OUT/nordland.geojson"

echo "== match the winter traversal against the summer map"
"$BIN/mapmatch" --map "$OUT/nordland.h5" --query "$OUT/winter.csv" \
  --ground-truth "$EX/gt.csv" --tolerance 5 \
  --output "$OUT/results.jsonl" --plot "$OUT/matches.png" --pr-curve "$OUT/pr.png"

echo
echo "Pictures: $OUT/matches.png (query x database, ground truth band and matches),"
echo "          $OUT/pr.png (precision-recall curve); per-query results: $OUT/results.jsonl;"
echo "          route for QGIS / web maps: $OUT/nordland.geojson"
