#!/usr/bin/env bash
# The Snakemake workflow examples/workflow/Snakefile on real images (Gardens Point day_left,
# 200 frames) in 4 shards: the merged map equals one mapbuild of the same input; a shard that
# fails and one that is killed are rebuilt alone on the next run (then the merge); a complete
# run has nothing left to do; no temporary file remains.
# $1 = tools directory, $2 = the Snakefile.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"  # TMP, PY, DATA, fail, expect_fail, need_dataset
TOOLS="$1"
SNAKEFILE="$2"
if ! command -v snakemake >/dev/null; then
  [[ "${CI:-}" == true ]] && fail "snakemake is not installed (Debian package snakemake)"
  echo "SKIPPED: snakemake is not installed"
  exit 77
fi
need_dataset "$DATA/gardens_point/day_left.txt"
sed "s|^|$DATA/gardens_point/|" "$DATA/gardens_point/day_left.txt" >"$TMP/day_left.txt"

# The tools folder (config `bin`), with a mapbuild that fails once for shard 3 and is killed
# (SIGKILL, mid-build) once for shard 2 while the flag files exist: a failed job and a job
# killed on a cluster node.
mkdir "$TMP/bin"
for t in mapvocab mapmerge mapinfo; do ln -s "$TOOLS/$t" "$TMP/bin/$t"; done
cat >"$TMP/bin/mapbuild" <<WRAP
#!/usr/bin/env bash
if [[ -e "$TMP/fail-once" && " \$* " == *" --shard 3/4 "* ]]; then
  rm -f "$TMP/fail-once"
  echo "mapbuild: shard 3 failed (test)" >&2
  exit 1
fi
if [[ -e "$TMP/kill-once" && " \$* " == *" --shard 2/4 "* ]]; then
  rm -f "$TMP/kill-once"
  "$TOOLS/mapbuild" "\$@" &
  pid=\$!
  # Killed while it writes its output (its temporary file exists): a fixed delay raced a
  # build that can finish in about 0.5 s, and a 1 ms sleep between looks could miss the
  # write. Polled with shell builtins only (no process per look), until it exits.
  while kill -0 \$pid 2>/dev/null; do
    compgen -G "$TMP/maps/day_left.h5.parts/.shard-002-of-004.h5.tmp-*" >/dev/null && break
  done
  kill -9 \$pid
  wait \$pid
  exit \$?
fi
exec "$TOOLS/mapbuild" "\$@"
WRAP
chmod +x "$TMP/bin/mapbuild"

OUT="$TMP/maps/day_left.h5"
PARTS="$OUT.parts"
CHANNELS="ldb/color,bow/color"
run() {
  snakemake -s "$SNAKEFILE" --directory "$TMP/wd" --cores 2 "$@" --config \
    traversal="$TMP/day_left.txt" shards="${SHARDS:-4}" output="$OUT" bin="$TMP/bin" \
    mapbuild_args="--channels $CHANNELS" mapvocab_args="--frame-stride 5 --branching 4 --depth 3"
}
# Jobs of rule $1 that a run's log ($2) started.
jobs_of() { grep -c "^rule $1:" "$2" || true; }

# Run 1: shard 3 fails, shard 2 is killed; --keep-going lets the other shards finish; no
# merged map, no partial shard.
touch "$TMP/fail-once" "$TMP/kill-once"
if run --keep-going >"$TMP/run1.log" 2>&1; then cat "$TMP/run1.log"; fail "run 1 should fail"; fi
[[ ! -e "$TMP/kill-once" ]] || fail "shard 2 was not started"
for k in 1 4; do [[ -s "$PARTS/shard-00$k-of-004.h5" ]] || fail "shard $k missing after run 1"; done
[[ ! -e "$PARTS/shard-002-of-004.h5" ]] || fail "the killed shard left an output"
[[ ! -e "$PARTS/shard-003-of-004.h5" ]] || fail "the failed shard left an output"
[[ ! -e "$OUT" ]] || fail "a merged map exists although a shard failed"
[[ "$(jobs_of vocabulary "$TMP/run1.log")" -eq 1 ]] || fail "run 1: vocabulary not trained once"

# Run 2: only the failed and the killed shard are rebuilt, then the merge and the validation.
run >"$TMP/run2.log" 2>&1 || { cat "$TMP/run2.log"; fail "run 2 failed"; }
[[ "$(jobs_of shard "$TMP/run2.log")" -eq 2 ]] || { cat "$TMP/run2.log"; fail "run 2 should rebuild 2 shards"; }
grep -q "wildcards: k=002" "$TMP/run2.log" || fail "run 2 did not rebuild shard 2"
grep -q "wildcards: k=003" "$TMP/run2.log" || fail "run 2 did not rebuild shard 3"
[[ "$(jobs_of vocabulary "$TMP/run2.log")" -eq 0 ]] || fail "run 2 retrained the vocabulary"
[[ "$(jobs_of merge "$TMP/run2.log")" -eq 1 ]] || fail "run 2 did not merge"
grep -q "validation: *ok" "$OUT.validated" || fail "validation report"

# The merged map equals one build of the same input (same vocabulary; shards and merges carry
# no calibration sample, so neither does this build).
"$TOOLS/mapbuild" --traversal "$TMP/day_left.txt" --channels "$CHANNELS" \
  --vocabulary "$PARTS/vocabulary.h5" --no-calibration --quiet -o "$TMP/single.h5"
same_content "$OUT" "$TMP/single.h5" >/dev/null || fail "4-shard workflow map differs from one build"

# Complete: nothing to do.
run >"$TMP/run4.log" 2>&1 || fail "run 4 failed"
grep -q "Nothing to be done" "$TMP/run4.log" || { cat "$TMP/run4.log"; fail "run 4 had work"; }

# Bad configuration: a clear error naming the key.
SHARDS=1 expect_fail 1 "shards.*must be >= 2" run
# Only the SIGKILLed build may leave its temporary file (AtomicOutput: never the final name).
leftover=$(find "$TMP/maps" -name '*.tmp*' | grep -v "shard-002-of-004.h5.tmp-" || true)
[[ -z "$leftover" ]] || fail "temporary files left behind: $leftover"
echo "workflow: 4 shards merged equal one build; failed and lost shards rebuilt alone"
