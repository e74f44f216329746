cmake_minimum_required(VERSION 3.22)
# C is enabled because FindHDF5 needs it.
project(mpr VERSION 0.1.0 DESCRIPTION "Multimodal visual place recognition route maps (after OpenMPR)"
        LANGUAGES C CXX)

option(MPR_BUILD_TESTS "Build the Catch2 test suites and tool tests" ON)
option(MPR_BUILD_TOOLS "Build the command-line tools" ON)
option(MPR_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(MPR_BUILD_PYTHON "Build the mpr Python module (needs Debian's pybind11-dev)" ON)
option(MPR_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (clang only; see .ci/fuzz.sh)" OFF)
set(MPR_SANITIZE "" CACHE STRING "Sanitizers to build with: empty, 'address;undefined' or 'thread'")
set(MPR_DATASETS_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared/datasets" CACHE PATH
    "Real place-recognition datasets (tests; overridden at run time by env MPR_DATASETS_DIR)")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(MprDependencies)
include(MprTargets)

add_subdirectory(libmap)
add_subdirectory(libmatch)
if(MPR_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
# Tests that feed corrupt HDF5 files (tests/, tests/fuzz): under ASan they unwind every
# allocation fully (HDF5 has no frame pointers), so that the one narrow suppression of an
# HDF5-internal leak on corrupt object headers (tests/lsan_suppressions.txt, exported by
# .ci/sanitize.sh) matches.
set(MPR_CORRUPT_HDF5_ASAN_OPTIONS "")
if("address" IN_LIST MPR_SANITIZE)
  set(MPR_CORRUPT_HDF5_ASAN_OPTIONS "ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:abort_on_error=1:detect_stack_use_after_return=1:fast_unwind_on_malloc=0")
endif()
if(MPR_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MPR_BUILD_BENCHMARKS)
  add_subdirectory(tests/bench)
endif()
# Fuzz targets: their corpus replays are ordinary tests; the libFuzzer binaries need
# MPR_BUILD_FUZZERS (tests/fuzz/CMakeLists.txt).
if(MPR_BUILD_FUZZERS OR MPR_BUILD_TESTS)
  add_subdirectory(tests/fuzz)
endif()

# Package config so that another CMake project can find_package(mpr) and link mpr::map / mpr::match.
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/mprConfig.cmake.in "${CMAKE_CURRENT_BINARY_DIR}/mprConfig.cmake"
                              INSTALL_DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/mpr")
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/mprConfigVersion.cmake"
                                 COMPATIBILITY SameMajorVersion)
install(EXPORT mprTargets NAMESPACE mpr:: DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/mpr")
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/mprConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/mprConfigVersion.cmake"
              cmake/MprGeographicLib.cmake
        DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/mpr")
install(DIRECTORY schemas/ DESTINATION "${CMAKE_INSTALL_DATADIR}/mpr/schemas")
