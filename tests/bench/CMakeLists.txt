# Benchmarks: programs that print measured figures (never timed unit tests).
# `cmake --build build --target bench` builds them all and runs them.
add_custom_target(bench)

# Tuner: paper-size genetic search + sweeps on a 200 x 200 problem.
mpr_add_executable(NAME bench_tune SOURCES bench_tune.cc DEPS mpr_match_tune)
add_custom_target(run_bench_tune COMMAND bench_tune DEPENDS bench_tune USES_TERMINAL)
add_dependencies(bench run_bench_tune)

# Descriptor extraction at 320x240, one thread.
mpr_add_executable(NAME bench_descriptors SOURCES bench_descriptors.cc
                   DEPS mpr_match_descriptors mpr_match_cnn)
target_compile_definitions(bench_descriptors PRIVATE
  MPR_DEFAULT_DATASETS_DIR="${MPR_DATASETS_DIR}")
add_custom_target(run_bench_descriptors COMMAND bench_descriptors DEPENDS bench_descriptors
                  USES_TERMINAL)
add_dependencies(bench run_bench_descriptors)

# Long-run memory: 100k PushDescriptors queries on a synthetic 10k-frame map, RSS every 10k.
mpr_add_executable(NAME bench_stream_memory SOURCES bench_stream_memory.cc DEPS mpr_match_matcher)
add_custom_target(run_bench_stream_memory COMMAND bench_stream_memory DEPENDS bench_stream_memory
                  USES_TERMINAL)
add_dependencies(bench run_bench_stream_memory)

# Map building: frames/s color-only and color+depth+infrared; stored bytes per frame per
# channel.
mpr_add_executable(NAME bench_mapbuild SOURCES bench_mapbuild.cc
                   DEPS mpr_match_build mpr_map_reader opencv_imgcodecs)
target_compile_definitions(bench_mapbuild PRIVATE MPR_DEFAULT_DATASETS_DIR="${MPR_DATASETS_DIR}")
add_custom_target(run_bench_mapbuild COMMAND bench_mapbuild DEPENDS bench_mapbuild USES_TERMINAL)
add_dependencies(bench run_bench_mapbuild)

# Matcher: per-query time against 1k..1M-frame synthetic maps with/without GNSS gating,
# end-to-end with extraction, map load time and peak RSS.
mpr_add_executable(NAME bench_matcher SOURCES bench_matcher.cc
                   DEPS mpr_match_matcher mpr_match_build mpr_map_writer opencv_imgcodecs)
target_compile_definitions(bench_matcher PRIVATE MPR_DEFAULT_DATASETS_DIR="${MPR_DATASETS_DIR}")
add_custom_target(run_bench_matcher COMMAND bench_matcher DEPENDS bench_matcher USES_TERMINAL)
add_dependencies(bench run_bench_matcher)

# Video import: 1080p H.264 (derived from real stills), one kept frame per second, one core.
if(MPR_BUILD_TOOLS AND MPR_BUILD_TESTS)
  add_custom_target(run_bench_video_import
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/bench_video_import.sh $<TARGET_FILE_DIR:mapimport>
            $<TARGET_FILE:make_test_video> 3
    DEPENDS mapimport make_test_video USES_TERMINAL)
  add_dependencies(bench run_bench_video_import)
endif()

# Map memory: file size, load time and peak RSS of MapView::Open for a synthetic 1M-frame map
# with gist/color (float32 / q8 / q4) + ldb/color, in a fresh child process per map.
mpr_add_executable(NAME bench_map_memory SOURCES bench_map_memory.cc
                   DEPS mpr_match_matcher mpr_map_writer)
add_custom_target(run_bench_map_memory COMMAND bench_map_memory DEPENDS bench_map_memory
                  USES_TERMINAL)
add_dependencies(bench run_bench_map_memory)
# Ungated search: HNSW graph build, per-query time and agreement with the exhaustive search on
# a synthetic random-walk map of one dense channel (1M frames by default).
mpr_add_executable(NAME bench_ann SOURCES bench_ann.cc DEPS mpr_match_matcher)
add_custom_target(run_bench_ann COMMAND bench_ann DEPENDS bench_ann USES_TERMINAL)
add_dependencies(bench run_bench_ann)
# Merge: synthetic shards of one build (up to 1M frames in all) merged by the mapmerge tool
# (streaming): wall time, peak RSS of the merge process, file sizes; --in-memory also runs the
# in-memory merge for comparison.
if(TARGET mapmerge)
  mpr_add_executable(NAME bench_merge SOURCES bench_merge.cc
                     DEPS mpr_map_ops mpr_map_writer mpr_map_reader)
  target_compile_definitions(bench_merge PRIVATE MPR_MAPMERGE="$<TARGET_FILE:mapmerge>")
  add_dependencies(bench_merge mapmerge)
  add_custom_target(run_bench_merge COMMAND bench_merge DEPENDS bench_merge USES_TERMINAL)
  add_dependencies(bench run_bench_merge)
endif()

# Video import costs on one video: decoding every frame or keyframes only, demuxing, seeking,
# BGR conversion and image encoding (run under taskset -c 0; see docs/benchmarks.md).
mpr_add_executable(NAME bench_video_costs SOURCES bench_video_costs.cc
                   DEPS opencv_core opencv_imgcodecs opencv_videoio)

# Revisits within a segment (the calibrated decision's loop table): time and size, 4 walks.
mpr_add_executable(NAME bench_revisits SOURCES bench_revisits.cc DEPS mpr_map_core)
add_custom_target(run_bench_revisits COMMAND bench_revisits DEPENDS bench_revisits USES_TERMINAL)
add_dependencies(bench run_bench_revisits)
