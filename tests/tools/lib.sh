# Shared by the tool test scripts (sourced, not run): strict mode, a scratch directory, the
# datasets root and the checks every script uses.
#   TMP            scratch directory, removed when the script exits
#   PY             the Python interpreter used for JSON and HDF5 checks
#   DATA           the datasets root: env MPR_DATASETS_DIR, else the CMake cache entry
#                  (passed by ctest as MPR_DATASETS_DIR_DEFAULT)
#   fail MSG...                      print FAIL: MSG on stderr and exit 1
#   expect_fail CODE REGEX CMD...    CMD must exit with CODE and print REGEX on stderr
#   need_dataset PATH...             a missing path fails the test in CI (CI=true) and skips it
#                                    elsewhere (exit 77 = ctest SKIP_RETURN_CODE)
#   help_lists CMD... -- WORD...     `CMD... --help` must mention every WORD (an option name)
#   same_content A.h5 B.h5           every HDF5 dataset and attribute outside /provenance is
#                                    identical (same_map_content.py)
#   import_example BIN DIR           imports the bundled Nordland example (examples/nordland)
#                                    with BIN/mapimport: DIR/summer.csv, and DIR/winter.csv
#                                    (GNSS noised, seed 7, 10 m; frames 10 s apart)
#   build_example BIN DIR ARGS...    BIN/mapbuild of DIR/summer.csv: gist/color + ldb/color at
#                                    64x32, gate 500 m, quiet; ARGS add to it (e.g. -o OUT.h5)
set -euo pipefail
PY=/usr/bin/python3
DATA="${MPR_DATASETS_DIR:-${MPR_DATASETS_DIR_DEFAULT:-}}"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

expect_fail() {
  local code="$1" regex="$2"
  shift 2
  local rc=0
  "$@" >"$TMP/out" 2>"$TMP/err" || rc=$?
  [[ $rc -eq $code ]] || { cat "$TMP/err" >&2; fail "expected exit $code, got $rc: $*"; }
  grep -Eq -- "$regex" "$TMP/err" || { cat "$TMP/err" >&2; fail "stderr lacks /$regex/: $*"; }
}

need_dataset() {
  local p
  for p in "$@"; do
    [[ -e "$p" ]] && continue
    [[ "${CI:-}" == true ]] && fail "dataset missing in CI: $p (set MPR_DATASETS_DIR)"
    echo "SKIPPED: dataset missing: $p (set MPR_DATASETS_DIR)"
    exit 77
  done
}

help_lists() {
  local cmd=()
  while [[ $# -gt 0 && "$1" != "--" ]]; do cmd+=("$1"); shift; done
  shift
  "${cmd[@]}" --help >"$TMP/help"
  local w
  for w in "$@"; do
    grep -q -- "$w" "$TMP/help" || fail "${cmd[*]##*/} --help lacks $w"
  done
}

same_content() { "$PY" "$(dirname "${BASH_SOURCE[0]}")/same_map_content.py" "$1" "$2"; }

import_example() {
  local bin="$1" dir="$2" ex
  ex="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../examples/nordland" && pwd)"
  "$bin/mapimport" --images "$ex/summer.txt" --gnss "$ex/gps_summer.csv" -o "$dir/summer.csv" \
    2>/dev/null
  "$bin/mapimport" --images "$ex/winter.txt" --gnss "$ex/gps_winter.csv" --gnss-noise-m 10 \
    --noise-seed 7 --frame-interval-s 10 -o "$dir/winter.csv" 2>/dev/null
}

build_example() {
  local bin="$1" dir="$2"
  shift 2
  "$bin/mapbuild" --traversal "$dir/summer.csv" --channels gist/color,ldb/color --image-size 64x32 \
    --gist-internal-width 64 --gist-internal-height 32 --gnss-radius-m 500 --quiet "$@"
}
