# ctest cases for the command-line tools: help, end-to-end runs, expected failures.
# mpr_tool_test(<name> <script> [args...]) runs tests/tools/<script> with bash; the script gets
# the tools' directory as $1 then its own args. Environment: MPR_DATASETS_DIR.
function(mpr_tool_test name script)
  add_test(NAME tool:${name}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${script} $<TARGET_FILE_DIR:mapinfo> ${ARGN})
  # Exit code 77: the script skips (datasets missing outside CI).
  set_tests_properties(tool:${name} PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77
    ENVIRONMENT "MPR_DATASETS_DIR_DEFAULT=${MPR_DATASETS_DIR};MPR_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
# Photos with EXIF capture times: a test helper tags copies of real frames (libexiv2).
mpr_add_executable(NAME tag_test_photo SOURCES tag_test_photo.cc DEPS CLI11::CLI11 exiv2lib)
mpr_tool_test(mapimport mapimport_test.sh $<TARGET_FILE:tag_test_photo>)
mpr_tool_test(mapmerge mapmerge_test.sh $<TARGET_FILE:make_ops_test_map>)
mpr_tool_test(maptrim maptrim_test.sh $<TARGET_FILE:make_ops_test_map>)
mpr_tool_test(mapinfo mapinfo_test.sh $<TARGET_FILE:make_test_map>)
mpr_tool_test(maptune maptune_test.sh)

# mapmatch: the test builds its own small map with real descriptors.
mpr_add_executable(NAME make_match_test_map SOURCES make_match_test_map.cc
                   DEPS mpr_match_descriptors mpr_map_import mpr_map_writer)
mpr_tool_test(mapmatch mapmatch_test.sh $<TARGET_FILE:make_match_test_map>)
mpr_tool_test(mapeval_descriptors mapeval_descriptors_test.sh)
mpr_tool_test(mapeval_matcher mapeval_matcher_test.sh)
# Reliability: bad-input table and untrusted maps; kills at random points.
mpr_tool_test(bad_input bad_input_test.sh $<TARGET_FILE:make_test_video>)
if(MPR_CORRUPT_HDF5_ASAN_OPTIONS)  # crafted and bit-flipped maps (tests/CMakeLists.txt)
  set_property(TEST tool:bad_input APPEND PROPERTY ENVIRONMENT "${MPR_CORRUPT_HDF5_ASAN_OPTIONS}")
endif()
mpr_tool_test(crash_safety crash_safety_test.sh)
mpr_tool_test(mapbuild mapbuild_test.sh)
# The sharded-build Snakemake workflow (examples/workflow), run locally with 2 cores.
mpr_tool_test(workflow workflow_test.sh ${PROJECT_SOURCE_DIR}/examples/workflow/Snakefile)
mpr_tool_test(package package_test.sh)
mpr_tool_test(mapmatch_params mapmatch_params_test.sh)
# cnn/color: the shipped network by default, a user network carried in the map, allow-list.
mpr_tool_test(cnn_network cnn_network_test.sh)
mpr_tool_test(map_regression map_regression_test.sh)
mpr_tool_test(offroute offroute_test.sh)

# mapimport --video: a derived test video from real frames (OpenCV VideoWriter).
mpr_add_executable(NAME make_test_video SOURCES make_test_video.cc
                   DEPS opencv_core opencv_imgcodecs opencv_imgproc opencv_videoio CLI11::CLI11)
mpr_tool_test(mapimport_video mapimport_video_test.sh $<TARGET_FILE:make_test_video>)
mpr_tool_test(mapcalibrate mapcalibrate_test.sh)
# Compact storage of float channels: mapbuild/maptrim --storage, mapinfo, mapmatch, mapmerge.
mpr_tool_test(storage storage_test.sh)
mpr_tool_test(mapindex mapindex_test.sh)
# examples/device built against an installed tree and run on a video.
mpr_tool_test(device_example device_example_test.sh $<TARGET_FILE:make_match_test_map>
              $<TARGET_FILE:make_test_video>)
# Maps fit to ship: --drop-sources, signatures (mapsign, --sign-key, --trusted-keys).
mpr_tool_test(mapsign mapsign_test.sh $<TARGET_FILE:make_match_test_map>)
# mapmatch live input (video, realtime policy, NMEA, gpsd via gpsfake).
mpr_tool_test(mapmatch_live mapmatch_live_test.sh $<TARGET_FILE:make_match_test_map>
              $<TARGET_FILE:make_test_video>)

# The longest runs start first. ctest -j orders tests by COST when it has no timing record of an
# earlier run in the build folder (CI's clean clone); defined last, these would otherwise start
# last and leave one core working alone on them at the end (minutes under the sanitizers).
# Seconds measured 2026-12-25 on 2 cores: the ASan+UBSan run where it runs them, else release.
foreach(long IN ITEMS mapmatch_live:300 maptune:210 offroute:200 bad_input:130 mapcalibrate:95
                      mapindex:80 mapimport_video:75 mapmatch:55 crash_safety:40 mapbuild:38
                      mapeval_descriptors:30 mapsign:20 device_example:15)
  string(REPLACE ":" ";" long "${long}")
  list(GET long 0 name)
  list(GET long 1 seconds)
  set_tests_properties(tool:${name} PROPERTIES COST ${seconds})
endforeach()
