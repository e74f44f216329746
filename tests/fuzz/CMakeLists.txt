# Fuzz targets (results in docs/reliability.md).
#
# Every target <t> is one source defining LLVMFuzzerTestOneInput. It is always built as a plain
# executable <t>_replay (normal compiler, replay_main.cc) and registered as the ctest case
# fuzz_replay:<t>, which feeds it every file of corpus/<t>/ (the seed corpus plus every input
# that ever crashed: the regression tests). With -DMPR_BUILD_FUZZERS=ON (clang only) the same
# source is also linked with libFuzzer into <t> (-fsanitize=fuzzer,address,undefined);
# .ci/fuzz.sh configures such a build and runs each target for a bounded time.
set(FUZZ_DIR ${CMAKE_CURRENT_SOURCE_DIR})

if(MPR_BUILD_FUZZERS AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "MPR_BUILD_FUZZERS needs clang (e.g. CXX=clang++-14 CC=clang-14); "
                      "the compiler is ${CMAKE_CXX_COMPILER_ID}")
endif()

add_library(mpr_fuzz_util STATIC fuzz_util.cc)
target_compile_features(mpr_fuzz_util PUBLIC cxx_std_17)
target_include_directories(mpr_fuzz_util PUBLIC ${FUZZ_DIR})
mpr_apply_sanitizers(mpr_fuzz_util)
if(MPR_BUILD_FUZZERS)
  target_compile_options(mpr_fuzz_util PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
endif()

# mpr_fuzz_target(<name> DEPS ...)
function(mpr_fuzz_target name)
  cmake_parse_arguments(A "" "" "DEPS" ${ARGN})
  mpr_add_executable(NAME ${name}_replay SOURCES ${name}.cc replay_main.cc
                     DEPS mpr_fuzz_util ${A_DEPS})
  target_include_directories(${name}_replay PRIVATE ${PROJECT_SOURCE_DIR}/libmap/src)
  if(MPR_BUILD_TESTS)
    add_test(NAME fuzz_replay:${name} COMMAND ${name}_replay ${FUZZ_DIR}/corpus/${name})
    set_tests_properties(fuzz_replay:${name} PROPERTIES TIMEOUT 600)
    if("address" IN_LIST MPR_SANITIZE)
      # Full allocation stacks through HDF5 (no frame pointers there), so that the one narrow
      # suppression of an HDF5-internal leak on corrupt files matches (docs/reliability.md).
      set_tests_properties(fuzz_replay:${name} PROPERTIES ENVIRONMENT
        "${MPR_CORRUPT_HDF5_ASAN_OPTIONS};LSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/tests/lsan_suppressions.txt:print_suppressions=0")
    endif()
  endif()
  if(MPR_BUILD_FUZZERS)
    add_executable(${name} ${name}.cc)
    target_compile_features(${name} PRIVATE cxx_std_17)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/libmap/src)
    target_link_libraries(${name} PRIVATE mpr_fuzz_util ${A_DEPS})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined
                                           -fno-omit-frame-pointer -g)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  endif()
endfunction()

mpr_fuzz_target(fuzz_map_loader DEPS mpr_map_reader mpr_match_matcher mpr_match_cnn)
mpr_fuzz_target(fuzz_manifest DEPS mpr_map_import)
mpr_fuzz_target(fuzz_openmpr DEPS mpr_map_import)
mpr_fuzz_target(fuzz_gnss_csv DEPS mpr_map_import)
mpr_fuzz_target(fuzz_ground_truth DEPS mpr_map_import)
mpr_fuzz_target(fuzz_config DEPS mpr_match_tune CLI11::CLI11)
