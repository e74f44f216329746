#!/usr/bin/env bash
# Installs the build into a temporary prefix and builds tests/package against it with
# find_package(mpr): the exported package config and targets must work for another project.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS=$1
BUILD=$(cd "$TOOLS/.." && pwd)
T=$TMP
cmake --install "$BUILD" --prefix "$T/prefix" > "$T/install.log"
cmake -S "$MPR_SOURCE_DIR/tests/package" -B "$T/build" -DCMAKE_PREFIX_PATH="$T/prefix" \
  -DCMAKE_BUILD_TYPE=Release > "$T/configure.log" || { cat "$T/configure.log"; exit 1; }
cmake --build "$T/build" > "$T/build.log" || { cat "$T/build.log"; exit 1; }
"$T/build/consumer"
[ -x "$T/prefix/bin/mapbuild" ] || { echo "FAIL: mapbuild not installed"; exit 1; }
[ -f "$T/prefix/include/mpr/map/core/route_map.h" ] || { echo "FAIL: headers not installed"; exit 1; }
echo "package test passed"
